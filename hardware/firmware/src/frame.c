/* Frame decoder, CRC and VLQ.  The decoder follows hardware/framing.py byte
 * for byte: a bad CRC (or a LEN outside 2..MAX_PAYLOAD+2) drops the start
 * byte and hunts for the next 7E; every byte not in an accepted frame is
 * counted as rejected. */
#include <avr/pgmspace.h>
#include <string.h>
#include "config.h"
#include "frame.h"
#include "session.h"

#define MAX_BODY (MAX_PAYLOAD + 2)
#define MAX_FRAME (MAX_BODY + 4)

static const uint16_t crc_table[256] PROGMEM = {
#include "crc_table.inc"
};

uint16_t crc16(const uint8_t *p, uint8_t n, uint16_t crc)
{
    while (n--)
        crc = (crc << 8) ^ pgm_read_word(&crc_table[(uint8_t)(crc >> 8) ^ *p++]);
    return crc;
}

static uint8_t buf[MAX_FRAME];
static uint8_t nbuf;
static uint32_t rejected;
static uint32_t last_ms;

uint32_t frame_rejected(void) { return rejected; }

/* scan the buffer from `i` as framing.py's feed() does, keep the unresolved tail */
static void scan(uint8_t i)
{
    uint8_t n = nbuf;
    while (i < n) {
        if (buf[i] != FRAME_SYNC) {
            uint8_t j = i;
            while (j < n && buf[j] != FRAME_SYNC)
                j++;
            rejected += j - i;
            i = j;
            continue;
        }
        if (i + 2 > n)
            break;
        uint8_t ln = buf[i + 1];
        if (ln < FRAME_MIN_BODY || ln > MAX_BODY) {
            rejected++;
            i++;
            continue;
        }
        uint16_t end = (uint16_t)i + 2 + ln + 2;
        if (end > n)
            break;
        uint16_t c = crc16(&buf[i + 1], ln + 1, 0xFFFF);
        if (c == ((uint16_t)buf[end - 2] << 8 | buf[end - 1])) {
            session_frame(buf[i + 2], buf[i + 3], &buf[i + 4], ln - 2);
            i = end;
        } else {
            rejected++;
            i++;
        }
    }
    memmove(buf, buf + i, n - i);
    nbuf = n - i;
}

void frame_feed(uint8_t b, uint32_t now_ms)
{
    last_ms = now_ms;
    if (nbuf == 0 && b != FRAME_SYNC) {
        rejected++;             /* fast path for garbage between frames */
        return;
    }
    buf[nbuf++] = b;
    /* a started frame with a plausible LEN: nothing to decide before its last
     * byte, so do not rescan the whole buffer per byte (that cost O(n) a byte
     * and fell behind the line rate for frames above ~110 bytes) */
    if (buf[0] == FRAME_SYNC && nbuf >= 2 && buf[1] >= FRAME_MIN_BODY && buf[1] <= MAX_BODY
        && nbuf < (uint16_t)buf[1] + 4)
        return;
    if (nbuf >= 2)
        scan(0);
}

void frame_poll(uint32_t now_ms)
{
    if (nbuf && now_ms - last_ms > FRAME_TIMEOUT_MS) {
        rejected++;             /* the stalled start byte */
        scan(1);
        last_ms = now_ms;
    }
}

/* ------------------------------------------------------------ VLQ */

uint8_t vlq_put_u(uint8_t *out, uint32_t v)
{
    uint8_t n = 0;
    while (v >= 0x80) {
        out[n++] = (uint8_t)(v | 0x80);
        v >>= 7;
    }
    out[n++] = (uint8_t)v;
    return n;
}

uint8_t vlq_put_i(uint8_t *out, int32_t v)
{
    uint32_t z = v >= 0 ? (uint32_t)v << 1 : (((uint32_t)(-(v + 1))) << 1) + 1;
    return vlq_put_u(out, z);
}

int8_t vlq_get(const uint8_t *p, uint8_t len, uint8_t *pos, uint64_t *v)
{
    uint8_t i = *pos, shift = 0;
    uint32_t lo = 0;            /* first 28 bits without 64-bit arithmetic */
    uint64_t hi = 0;
    for (;;) {
        if (i >= len)
            return -1;          /* truncated */
        uint8_t b = p[i++];
        if (shift < 28)
            lo |= (uint32_t)(b & 0x7F) << shift;
        else
            hi |= (uint64_t)(b & 0x7F) << (shift - 28);
        if (!(b & 0x80)) {
            if (b == 0 && shift)
                return -1;      /* overlong */
            if (shift >= 63 && (b & 0x7E))
                return -1;      /* beyond 64 bits */
            *v = (hi << 28) | lo;
            *pos = i;
            return 0;
        }
        shift += 7;
        if (shift > 63)
            return -1;
    }
}

int64_t vlq_unzigzag(uint64_t z)
{
    return (z & 1) ? -(int64_t)(z >> 1) - 1 : (int64_t)(z >> 1);
}
