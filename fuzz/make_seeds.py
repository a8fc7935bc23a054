"""Cuts a Patchmaster bundle down to one group/series/sweep with N samples per trace (keeping the
first .pgf stimulation and .amp series): small fuzz seeds. Usage: python3 fuzz/make_seeds.py IN.dat OUT.dat N"""
import struct, sys
src, dst, npts = sys.argv[1], sys.argv[2], int(sys.argv[3])
b = open(src, 'rb').read()
items = {}
for k in range(12):
    o = 64 + 16 * k
    st, ln = struct.unpack_from('<ii', b, o)
    ext = b[o+8:o+16].split(b'\0')[0].decode()
    if ext: items[ext] = (st, ln, k)

def parse(start):
    levels = struct.unpack_from('<i', b, start + 4)[0]
    sizes = list(struct.unpack_from('<%di' % levels, b, start + 8))
    pos = [start + 8 + 4 * levels]
    def node(level):
        rec = b[pos[0]:pos[0] + sizes[level]]; pos[0] += sizes[level]
        n = struct.unpack_from('<i', b, pos[0])[0]; pos[0] += 4
        return [level, bytearray(rec), [node(level + 1) for _ in range(n)]]
    return sizes, node(0)

def emit(sizes, root):
    out = bytearray(b'eerT' + struct.pack('<i', len(sizes)) + struct.pack('<%di' % len(sizes), *sizes))
    def rec(n):
        out.extend(n[1]); out.extend(struct.pack('<i', len(n[2])))
        for c in n[2]: rec(c)
    rec(root)
    return bytes(out)

psizes, pul = parse(items['.pul'][0])
g = pul[2][0]; s = g[2][0]; w = s[2][0]
pul[2] = [g]; g[2] = [s]; s[2] = [w]
data = bytearray()
for t in w[2]:
    off, n = struct.unpack_from('<ii', t[1], 40)
    fmt = t[1][70]; width = [2, 4, 4, 8][fmt]
    struct.pack_into('<ii', t[1], 40, 256 + len(data), npts)
    data += b[off:off + npts * width]
newpul = emit(psizes, pul)
out = bytearray(b[:256])
for k in range(12):
    struct.pack_into('<ii', out, 64 + 16 * k, 0, 0)
    out[64 + 16 * k + 8:64 + 16 * k + 16] = b'\0' * 8
def put(slot, ext, start, length):
    struct.pack_into('<ii', out, 64 + 16 * slot, start, length)
    out[64 + 16 * slot + 8:64 + 16 * slot + 8 + len(ext)] = ext.encode()
body = bytearray(data)
put(0, '.dat', 256, len(data))
put(1, '.pul', 256 + len(body), len(newpul)); body += newpul
if '.pgf' in items:
    gs, pgf = parse(items['.pgf'][0]); pgf[2] = pgf[2][:1]
    for ch in pgf[2][0][2]:
        pass
    e = emit(gs, pgf); put(2, '.pgf', 256 + len(body), len(e)); body += e
if '.amp' in items:
    gs, amp = parse(items['.amp'][0]); amp[2] = amp[2][:1]
    e = emit(gs, amp); put(3, '.amp', 256 + len(body), len(e)); body += e
open(dst, 'wb').write(bytes(out + body))
print(dst, len(out + body))
