/* Sequence numbers, held frames, NAKs and the reply cache. */
#ifndef SESSION_H
#define SESSION_H
#include <stdint.h>

void session_frame(uint8_t seq, uint8_t type, const uint8_t *p, uint8_t len);
uint32_t session_duplicates(void);
uint32_t session_resent(void);

#endif
