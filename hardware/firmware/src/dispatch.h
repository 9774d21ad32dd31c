/* Message decoding (by the generated table) and the command handlers. */
#ifndef DISPATCH_H
#define DISPATCH_H
#include <stdint.h>

#define REPLY_MAX 100

struct reply {
    uint8_t type, len;
    uint8_t p[REPLY_MAX];
};

/* execute one in-order frame and build its reply */
void dispatch(uint8_t seq, uint8_t type, const uint8_t *p, uint8_t len, struct reply *r);
void dispatch_nak(uint8_t expected, struct reply *r);

#endif
