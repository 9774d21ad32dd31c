/* Frames on the wire (7E | LEN | SEQ | TYPE | payload | CRC16 big-endian),
 * CRC-16/CCITT-FALSE and the VLQ integer encoding (hardware/PROTOCOL.md). */
#ifndef FRAME_H
#define FRAME_H
#include <stdint.h>

#define FRAME_SYNC 0x7E
#define FRAME_MIN_BODY 2

uint16_t crc16(const uint8_t *p, uint8_t n, uint16_t crc);

/* decoder: bytes in, session_frame() called for every valid frame */
void frame_feed(uint8_t b, uint32_t now_ms);
void frame_poll(uint32_t now_ms);        /* gives up a partial frame stalled for 20 ms */
uint32_t frame_rejected(void);           /* bytes not part of an accepted frame */

/* VLQ: put returns bytes written; get returns 0, or -1 on a malformed value */
uint8_t vlq_put_u(uint8_t *out, uint32_t v);
uint8_t vlq_put_i(uint8_t *out, int32_t v);
int8_t vlq_get(const uint8_t *p, uint8_t len, uint8_t *pos, uint64_t *v);
int64_t vlq_unzigzag(uint64_t z);

#endif
