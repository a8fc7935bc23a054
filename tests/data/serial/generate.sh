#!/bin/sh
# Regenerates c_sketch_capture.bin: compiles the firmware sketch of docs/serial-protocol.md
# (extracted verbatim from the page) with a host main that "sends" three samples packets
# (a lone 0x00 first, as a board does at boot) to stdout.
set -eu
here=$(dirname "$0")
awk '/^```c/{f=1;next} /^```/{f=0} f' "$here/../../../docs/serial-protocol.md" > "$here/sketch.c"
cc -Wall -O2 -o "$here/sketch" "$here/c_sketch_main.c"
"$here/sketch" > "$here/c_sketch_capture.bin"
rm -f "$here/sketch" "$here/sketch.c"
