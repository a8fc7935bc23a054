#include <stdio.h>
#include <stdint.h>
#include <stddef.h>
void write_bytes(const uint8_t *b, size_t n) { fwrite(b, 1, n, stdout); }
#include "sketch.c"
int main(void) {
    int16_t counts[2*S];
    fputc(0, stdout);
    for (int k = 0; k < 3; k++) {
        for (int i = 0; i < S; i++) { counts[2*i] = (int16_t)(k*1000 + i); counts[2*i+1] = (int16_t)(-i); }
        send_samples(counts, (uint64_t)k * S * 100000u);
    }
    return 0;
}
