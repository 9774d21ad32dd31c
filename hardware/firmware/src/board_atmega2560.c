/* Board file: Arduino Mega 2560 (ATmega2560 @ 16 MHz).
 *
 * Pins (docs/firmware.md has the table):
 *   STEP1 OC1A PB5 D11   STEP2 OC3A PE3 D5   STEP3 OC4A PH3 D6
 *   DIR1..3    PA0..PA2  D22, D23, D24
 *   ENABLE1..3 PC0..PC2  D37, D36, D35
 *   ESTOP      PE4 (INT4) D2, active low, internal pull-up
 *   FAULT LED  PB7 D13 (the on-board LED "L"; its OC0A/OC1C functions are unused)
 *   UART0      PE0/PE1 (the USB-serial bridge), 115200 8N1
 *
 * Timers 1, 3, 4 and 5 run in normal mode at 16 MHz / 8 = 2 MHz, started
 * together (GTCCR TSM/PSRSYNC), so TCNT1 = TCNT3 = TCNT4 = TCNT5 is the low
 * half of the board clock.  Each STEP pin is
 * driven by its timer's output-compare unit in toggle mode: the rising edge
 * is made by the hardware on the tick the segment names (OCRnA = tick - 1
 * matches one timer clock before, the pin toggles as TCNT reaches the tick);
 * the interrupt then programs the falling edge, computes the next step from
 * the segment while the pulse is high, waits for the falling edge and
 * programs the next rising edge (docs/firmware.md, "How a step is timed").
 * Timer5 (same clock) gives the millisecond tick and, with it, the high part
 * of the 32-bit board clock.
 */
#include <avr/interrupt.h>
#include <avr/io.h>
#include <avr/eeprom.h>
#include <avr/sleep.h>
#include <stddef.h>
#include "board.h"
#include "config.h"
#include "stepper_rt.h"

/* the chip and clock for simavr (libsimavr-dev); a build without it runs the same */
#if defined(__has_include)
#if __has_include("avr_mcu_section.h")
#include "avr_mcu_section.h"
AVR_MCU(16000000, "atmega2560");
#endif
#endif

#define BAUD_UBRR 16            /* U2X: 16 MHz / (8 * (16 + 1)) = 117 647 baud (-2.1 %: the Arduino setting) */
#define MS_TICKS 2000

static volatile uint32_t tick_base;     /* board tick of the last millisecond compare */
static volatile uint32_t millis;
static volatile uint8_t rx_buf[256], tx_buf[256];
static volatile uint8_t rx_head, rx_tail, tx_head, tx_tail;
static volatile uint8_t rx_lost;        /* received bytes lost, since board_uart_overruns() folded them */
static uint32_t rx_overruns;
static volatile uint8_t estop_edge;
static volatile uint8_t wake;

/* ------------------------------------------------------------ clock */

/* the 32-bit clock: the last millisecond tick plus the 16-bit counter since
 * (less than 65536 ticks as long as the millisecond interrupt runs) */
uint32_t board_clock(void)
{
    uint8_t s = SREG;
    cli();
    uint16_t lo = TCNT5;
    uint32_t base = tick_base;
    SREG = s;
    return base + (uint16_t)(lo - (uint16_t)base);
}

uint32_t board_millis(void)
{
    uint8_t s = SREG;
    cli();
    uint32_t m = millis;
    SREG = s;
    return m;
}

irqstate_t board_irq_save(void)
{
    uint8_t s = SREG;
    cli();
    return s;
}

void board_irq_restore(irqstate_t s) { SREG = s; }

/* Timer5 has the millisecond tick to itself: simavr re-arms all compares of
 * a timer on every OCR write, and a write that coincides with another
 * compare of the same timer can lose it; the step timers have one compare each. */
/* Preemptible around its update (a step compare need not wait for its
 * register saves); the update itself runs with interrupts off, so two
 * instances (one preempted for over a millisecond) still add up right. */
ISR(TIMER5_COMPA_vect, ISR_NOBLOCK)
{
    cli();
    OCR5A += MS_TICKS;
    tick_base += MS_TICKS;
    millis++;
    sei();
}

/* ------------------------------------------------------------ UART */

/* short: it delays the step interrupts.  (Not preemptible: with a second
 * byte already in the receiver, reading UDR0 leaves RXC set, and a handler
 * that re-enabled interrupts would run again inside itself on the same
 * ring slot.) */
ISR(USART0_RX_vect)
{
    uint8_t st = UCSR0A;
    uint8_t b = UDR0;
    uint8_t h = rx_head;
    if (st & _BV(DOR0))
        rx_lost++;
    if ((uint8_t)(h + 1) == rx_tail) {
        rx_lost++;
        return;
    }
    rx_buf[h] = b;
    rx_head = h + 1;
}

ISR(USART0_UDRE_vect)
{
    uint8_t t = tx_tail;
    if (t == tx_head) {
        UCSR0B &= ~_BV(UDRIE0);
        return;
    }
    UDR0 = tx_buf[t];
    tx_tail = t + 1;
}

int16_t board_uart_get(void)
{
    uint8_t t = rx_tail;
    if (t == rx_head)
        return -1;
    uint8_t b = rx_buf[t];
    rx_tail = t + 1;
    return b;
}

uint8_t board_uart_try_put(uint8_t b)
{
    uint8_t h = tx_head;
    if ((uint8_t)(h + 1) == tx_tail)
        return 0;
    tx_buf[h] = b;
    tx_head = h + 1;
    UCSR0B |= _BV(UDRIE0);
    return 1;
}

uint32_t board_uart_overruns(void)
{
    uint8_t s = SREG;
    cli();
    uint8_t n = rx_lost;
    rx_lost = 0;
    SREG = s;
    rx_overruns += n;
    return rx_overruns;
}

/* ------------------------------------------------------------ GPIO */

void board_enable(uint8_t axis, uint8_t on)
{
    uint8_t level = ENABLE_ACTIVE_HIGH ? on : !on;
    uint8_t s = SREG;
    cli();
    if (level)
        PORTC |= _BV(axis);
    else
        PORTC &= ~_BV(axis);
    SREG = s;
}

void board_dir(uint8_t axis, uint8_t level)
{
    uint8_t s = SREG;
    cli();
    if (level)
        PORTA |= _BV(axis);
    else
        PORTA &= ~_BV(axis);
    SREG = s;
}

void board_fault_led(uint8_t on)
{
    if (on)
        PORTB |= _BV(PB7);
    else
        PORTB &= ~_BV(PB7);
}

uint8_t board_estop_input(void) { return !(PINE & _BV(PE4)); }

uint8_t board_estop_take(void)
{
    uint8_t s = SREG;
    cli();
    uint8_t e = estop_edge;
    estop_edge = 0;
    SREG = s;
    return e;
}


/* ------------------------------------------------------------ steps */

/* Each axis's compare interrupt tests a bit of GPIOR0 (set while the next
 * edge is an ordinary step inside a fast segment) and picks one of two
 * handlers:
 *   fast (assembly): the rising edge just happened on the tick in OCRnA + 1.
 *         Compute the next step (t += iv, iv += add: 32-bit sums), end the
 *         pulse with a forced compare (FOCnA toggles the pin like a compare
 *         match, without a flag or an interrupt), once it has been high
 *         STEP_PULSE_TICKS, and program the next rising edge.  There is no
 *         falling-edge compare to wait for: the whole step is one pass.
 *   general (C, any cost): segment ends (the axis stopping, a slow next
 *         segment), slow segments (48-bit sums) and the intermediate
 *         compares of far steps (WAIT: compare unit disconnected from the pin).
 * A rising edge that is already too close to be programmed is moved later
 * and counted as late (never lost: a missed 16-bit compare would cost a
 * whole timer period). */
#define COM_TOGGLE _BV(COM1A0)          /* COMnA0 is bit 6 of TCCRnA on every 16-bit timer */
#define OCF _BV(OCF1A)                  /* OCFnA is bit 1 of TIFRn, OCIEnA bit 1 of TIMSKn */
#define OCIE _BV(OCIE1A)
#define FOC _BV(FOC1A)                  /* FOCnA is bit 7 of TCCRnC */

struct tregs {
    volatile uint16_t *ocr, *tcnt;
    volatile uint8_t *tccra, *tccrc, *tifr, *timsk;
};

static const struct tregs TR[3] = {
    {&OCR1A, &TCNT1, &TCCR1A, &TCCR1C, &TIFR1, &TIMSK1},
    {&OCR3A, &TCNT3, &TCCR3A, &TCCR3C, &TIFR3, &TIMSK3},
    {&OCR4A, &TCNT4, &TCCR4A, &TCCR4C, &TIFR4, &TIMSK4},
};

/* The fast handler in assembly (the C compiler's version needs half as many
 * cycles again: 14 registers saved, every sum through registers).
 * X (r26:27) holds the tick of this rising edge, then the next one's compare
 * value; Z (r30:31) the tick from which the pulse may end (this edge +
 * STEP_PULSE_TICKS), or the next slot when a segment ends.
 *
 * Coinciding axes: before leaving, the handler runs the step of every other
 * axis whose edge is pending (no second interrupt entry; the UART waits) —
 * unless the estop input is asserted (its interrupt comes first).
 *
 * Segment ends: when the next segment is queued and fast, the handler
 * programs its first step (the tick needs only the interval's integer part)
 * and leaves the rest of the load — interval, add, count, the next slot — to
 * __step_post, which runs once every pending axis's next edge is programmed:
 * segment changes of coinciding axes then do not delay each other's edges.
 * Until then the axis's fast bit is clear and its bit in GPIOR1 set, so no
 * step of it runs on the half-loaded state (the interrupt does not return
 * before __step_post).  A queue that is empty or a slow next segment goes
 * to the general handler before anything is touched. */
#define XS_(x) #x
#define XS(x) XS_(x)
/* struct seg offsets for the assembly (checked below) */
#define SEG_O_IV 0
#define SEG_O_ADD 4
#define SEG_O_FL 11
#define SEG_O_CNT 12
#define SEG_SIZE 18
_Static_assert(offsetof(struct seg, iv) == SEG_O_IV && offsetof(struct seg, add) == SEG_O_ADD &&
               offsetof(struct seg, flags) == SEG_O_FL && offsetof(struct seg, count) == SEG_O_CNT &&
               sizeof(struct seg) == SEG_SIZE, "struct seg layout (stepper_rt.h) and the assembly disagree");
_Static_assert(SEG_SLOW == 8 && SEG_CONST == 32 && SEG_DIRPIN == 4 && _SFR_IO_ADDR(PORTA) == 0x02 &&
               _SFR_IO_ADDR(GPIOR0) == 0x1E && _SFR_IO_ADDR(GPIOR1) == 0x2A && FOC == 0x80,
               "constants of the step handler's assembly");
_Static_assert(STEP_PULSE_TICKS >= 1 && STEP_PULSE_TICKS <= 63 && DIR_SETUP_TICKS >= 2 && DIR_SETUP_TICKS <= 63,
               "the step handler's assembly adds these with adiw (0..63)");
/* the estop input's pin (asserted low): another axis's step is not run
 * inline while it is asserted, so INT4 comes first.  (The pin, not INTF4:
 * simavr 1.6 keeps a 1 written to EIFR, so the flag would read as set for
 * ever and no step would be run inline in the simulation.) */
#define PINE_IO 0x0C
_Static_assert(_SFR_IO_ADDR(PINE) == PINE_IO && PE4 == 4, "PINE for the step handler's assembly");
/* Copy the segment at Z (flags in r25, count - 1 in r26:27) into running
 * block N: iv, add (0 when its constant-rate bit is set), left, DIR level,
 * and the block's constant-rate bit CB in GPIOR2.  LC/LE: local labels. */
#define FILL_BLOCK(N, LC, LE, CB)                                                              \
    "ldd r24, Z+" XS(SEG_O_IV) "+0\n\t" "sts %[iv" N "]+0, r24\n\t"                              \
    "ldd r24, Z+" XS(SEG_O_IV) "+1\n\t" "sts %[iv" N "]+1, r24\n\t"                              \
    "ldd r24, Z+" XS(SEG_O_IV) "+2\n\t" "sts %[iv" N "]+2, r24\n\t"                              \
    "ldd r24, Z+" XS(SEG_O_IV) "+3\n\t" "sts %[iv" N "]+3, r24\n\t"                              \
    "clr r24\n\t" "sbrc r25, 5\n\t" "rjmp " LC "f\n\t"                                           \
    "ldd r24, Z+" XS(SEG_O_ADD) "+0\n\t" "sts %[add" N "]+0, r24\n\t"                            \
    "ldd r24, Z+" XS(SEG_O_ADD) "+1\n\t" "sts %[add" N "]+1, r24\n\t"                            \
    "ldd r24, Z+" XS(SEG_O_ADD) "+2\n\t" "sts %[add" N "]+2, r24\n\t"                            \
    "ldd r24, Z+" XS(SEG_O_ADD) "+3\n\t" "sts %[add" N "]+3, r24\n\t"                            \
    "rjmp " LE "f\n\t"                                                                         \
    LC ": sts %[add" N "], r24\n\t" "sts %[add" N "]+1, r24\n\t" "sts %[add" N "]+2, r24\n\t"      \
    "sts %[add" N "]+3, r24\n\t"                                                                \
    LE ":\n\t"                                                                                  \
    "sts %[l" N "]+1, r27\n\t" "sts %[l" N "], r26\n\t" "in r24, 0x2B\n\t"                        \
    "andi r24, ~(1 << %[" CB "]) & 0xFF\n\t" "sbrc r25, 5\n\t" "ori r24, 1 << %[" CB "]\n\t"       \
    "out 0x2B, r24\n\t" "andi r25, " XS(SEG_DIRPIN) "\n\t" "sts %[dir" N "], r25\n\t"

#define STEP_FAST(K, N, VEC, TIFR_IO, AX, TIFR_A, BX, TIFR_B)                   \
ISR(VEC, ISR_NAKED)                                                             \
{                                                                               \
    __asm__ __volatile__(                                                       \
    "sbis 0x1E, %[bit]\n\t" "jmp __vector_step_general_" #K "\n\t"  \
    "push r24\n\t" "in r24, __SREG__\n\t" "push r24\n\t" "push r25\n\t" "push r26\n\t" "push r27\n\t" "push r30\n\t" "push r31\n\t"  \
    "__step_body_" #K ":\n\t"  \
    "sbic 0x1E, %[bb]\n\t" "rjmp 60f\n\t"  \
    "lds r24, %[l0]\n\t" "subi r24, 1\n\t" "brcc 9f\n\t"  \
    "lds r25, %[l0]+1\n\t" "subi r25, 1\n\t" "brcc 8f\n\t" "rjmp 16f\n\t"  \
    "8: sts %[l0]+1, r25\n\t"  \
    "9: sts %[l0], r24\n\t"  \
    "lds r24, %[t]\n\t" "lds r25, %[iv0]\n\t" "add r24, r25\n\t" "sts %[t], r24\n\t"  \
    "lds r24, %[t]+1\n\t" "lds r25, %[iv0]+1\n\t" "adc r24, r25\n\t" "sts %[t]+1, r24\n\t"  \
    "lds r26, %[t]+2\n\t" "lds r27, %[t]+3\n\t" "movw r30, r26\n\t"  \
    "lds r24, %[iv0]+2\n\t" "adc r26, r24\n\t" "lds r24, %[iv0]+3\n\t" "adc r27, r24\n\t"  \
    "sts %[t]+2, r26\n\t" "sts %[t]+3, r27\n\t"  \
    "in r24, 0x2B\n\t" "sbrc r24, %[bit]\n\t" "rjmp 33f\n\t"  \
    "lds r24, %[iv0]\n\t" "lds r25, %[add0]\n\t" "add r24, r25\n\t" "sts %[iv0], r24\n\t"  \
    "lds r24, %[iv0]+1\n\t" "lds r25, %[add0]+1\n\t" "adc r24, r25\n\t" "sts %[iv0]+1, r24\n\t"  \
    "lds r24, %[iv0]+2\n\t" "lds r25, %[add0]+2\n\t" "adc r24, r25\n\t" "sts %[iv0]+2, r24\n\t"  \
    "lds r24, %[iv0]+3\n\t" "lds r25, %[add0]+3\n\t" "adc r24, r25\n\t" "sts %[iv0]+3, r24\n\t"  \
    "33: clt\n\t"  \
    "20: adiw r30, " XS(STEP_PULSE_TICKS) "\n\t" "sbiw r26, 1\n\t"  \
    "lds r24, %[tcnt]\n\t" "lds r25, %[tcnt]+1\n\t" "cp r24, r30\n\t" "cpc r25, r31\n\t" "brmi 22f\n\t"  \
    "21: ldi r30, 0x80\n\t" "sts %[tccrc], r30\n\t" "brts 28f\n\t"  \
    "sub r24, r26\n\t" "sbc r25, r27\n\t" "adiw r24, 3\n\t" "brge 25f\n\t"  \
    "29: sts %[ocr]+1, r27\n\t" "sts %[ocr], r26\n\t"  \
    "24: sbis " XS(PINE_IO) ", 4\n\t" "rjmp 27f\n\t"  \
    "sbic %[tifr_a], 1\n\t" "rjmp 40f\n\t"  \
    "26: sbic %[tifr_b], 1\n\t" "rjmp 41f\n\t"  \
    "27: sbis " XS(PINE_IO) ", 4\n\t" "rjmp 1f\n\t"  \
    "in r24, 0x1E\n\t" "in r25, 0x2A\n\t" "com r25\n\t" "and r24, r25\n\t" "andi r24, 7\n\t" "breq 1f\n\t"  \
    "call __step_post\n\t"  \
    "1: pop r31\n\t" "pop r30\n\t" "pop r27\n\t" "pop r26\n\t" "pop r25\n\t" "pop r24\n\t" "out __SREG__, r24\n\t" "pop r24\n\t" "reti\n\t"  \
    "22: lds r24, %[tcnt]\n\t" "lds r25, %[tcnt]+1\n\t" "cp r24, r30\n\t" "cpc r25, r31\n\t" "brmi 22b\n\t" "rjmp 21b\n\t"  \
    "25: lds r24, %[tcnt]\n\t" "lds r25, %[tcnt]+1\n\t" "adiw r24, 4\n\t" "sts %[ocr]+1, r25\n\t" "sts %[ocr], r24\n\t"  \
    "32: lds r24, %[late]\n\t" "lds r25, %[late]+1\n\t" "adiw r24, 1\n\t" "sts %[late]+1, r25\n\t" "sts %[late], r24\n\t" "rjmp 24b\n\t"  \
    "28: lds r24, %[dirpin]\n\t" "tst r24\n\t" "breq 30f\n\t" "sbi 0x02, %[bit]\n\t" "rjmp 31f\n\t" "30: cbi 0x02, %[bit]\n\t"  \
    "31: lds r24, %[tcnt]\n\t" "lds r25, %[tcnt]+1\n\t" "sub r24, r26\n\t" "sbc r25, r27\n\t" "adiw r24, " XS(DIR_SETUP_TICKS - 1) "\n\t" "brge 3f\n\t" "rjmp 29b\n\t"  \
    "3: lds r26, %[tcnt]\n\t" "lds r27, %[tcnt]+1\n\t" "adiw r26, " XS(DIR_SETUP_TICKS) "\n\t" "sts %[ocr]+1, r27\n\t" "sts %[ocr], r26\n\t" "rjmp 32b\n\t"  \
    "40: sbis 0x1E, %[bit_a]\n\t" "rjmp 26b\n\t" "ldi r24, 2\n\t" "out %[tifr_a], r24\n\t" "jmp __step_body_" #AX "\n\t"  \
    "41: sbis 0x1E, %[bit_b]\n\t" "rjmp 27b\n\t" "ldi r24, 2\n\t" "out %[tifr_b], r24\n\t" "jmp __step_body_" #BX "\n\t"  \
    "16:\n\t"  \
    "in r24, 0x2A\n\t" "sbrs r24, %[bit]\n\t" "rjmp 11f\n\t"  \
    "andi r24, ~(%[stg]) & 0xFF\n\t" "out 0x2A, r24\n\t"  \
    "sbi 0x1E, %[bb]\n\t" "ldi r24, 1\n\t" "sts %[cur], r24\n\t"  \
    "lds r25, %[dir1]\n\t" "lds r24, %[dirpin]\n\t" "clt\n\t" "cp r25, r24\n\t" "breq 4f\n\t" "set\n\t" "sts %[dirpin], r25\n\t"  \
    "4:\n\t"  \
    "lds r24, %[iv1]\n\t" "sts %[t], r24\n\t" "lds r24, %[iv1]+1\n\t" "sts %[t]+1, r24\n\t"  \
    "lds r26, %[t]+2\n\t" "lds r27, %[t]+3\n\t" "movw r30, r26\n\t"  \
    "lds r24, %[iv1]+2\n\t" "add r26, r24\n\t" "lds r24, %[iv1]+3\n\t" "adc r27, r24\n\t"  \
    "sts %[t]+2, r26\n\t" "sts %[t]+3, r27\n\t"  \
    "in r24, 0x2B\n\t" "sbrc r24, %[bb]\n\t" "rjmp 20b\n\t"  \
    "lds r24, %[iv1]\n\t" "lds r25, %[add1]\n\t" "add r24, r25\n\t" "sts %[iv1], r24\n\t"  \
    "lds r24, %[iv1]+1\n\t" "lds r25, %[add1]+1\n\t" "adc r24, r25\n\t" "sts %[iv1]+1, r24\n\t"  \
    "lds r24, %[iv1]+2\n\t" "lds r25, %[add1]+2\n\t" "adc r24, r25\n\t" "sts %[iv1]+2, r24\n\t"  \
    "lds r24, %[iv1]+3\n\t" "lds r25, %[add1]+3\n\t" "adc r24, r25\n\t" "sts %[iv1]+3, r24\n\t"  \
    "rjmp 20b\n\t"  \
    "60:\n\t"  \
    "lds r24, %[l1]\n\t" "subi r24, 1\n\t" "brcc 9f\n\t"  \
    "lds r25, %[l1]+1\n\t" "subi r25, 1\n\t" "brcc 8f\n\t" "rjmp 61f\n\t"  \
    "8: sts %[l1]+1, r25\n\t"  \
    "9: sts %[l1], r24\n\t"  \
    "lds r24, %[t]\n\t" "lds r25, %[iv1]\n\t" "add r24, r25\n\t" "sts %[t], r24\n\t"  \
    "lds r24, %[t]+1\n\t" "lds r25, %[iv1]+1\n\t" "adc r24, r25\n\t" "sts %[t]+1, r24\n\t"  \
    "lds r26, %[t]+2\n\t" "lds r27, %[t]+3\n\t" "movw r30, r26\n\t"  \
    "lds r24, %[iv1]+2\n\t" "adc r26, r24\n\t" "lds r24, %[iv1]+3\n\t" "adc r27, r24\n\t"  \
    "sts %[t]+2, r26\n\t" "sts %[t]+3, r27\n\t"  \
    "in r24, 0x2B\n\t" "sbrc r24, %[bb]\n\t" "rjmp 33b\n\t"  \
    "lds r24, %[iv1]\n\t" "lds r25, %[add1]\n\t" "add r24, r25\n\t" "sts %[iv1], r24\n\t"  \
    "lds r24, %[iv1]+1\n\t" "lds r25, %[add1]+1\n\t" "adc r24, r25\n\t" "sts %[iv1]+1, r24\n\t"  \
    "lds r24, %[iv1]+2\n\t" "lds r25, %[add1]+2\n\t" "adc r24, r25\n\t" "sts %[iv1]+2, r24\n\t"  \
    "lds r24, %[iv1]+3\n\t" "lds r25, %[add1]+3\n\t" "adc r24, r25\n\t" "sts %[iv1]+3, r24\n\t"  \
    "rjmp 33b\n\t"  \
    "61:\n\t"  \
    "in r24, 0x2A\n\t" "sbrs r24, %[bit]\n\t" "rjmp 11f\n\t"  \
    "andi r24, ~(%[stg]) & 0xFF\n\t" "out 0x2A, r24\n\t"  \
    "cbi 0x1E, %[bb]\n\t" "ldi r24, 0\n\t" "sts %[cur], r24\n\t"  \
    "lds r25, %[dir0]\n\t" "lds r24, %[dirpin]\n\t" "clt\n\t" "cp r25, r24\n\t" "breq 7f\n\t" "set\n\t" "sts %[dirpin], r25\n\t"  \
    "7:\n\t"  \
    "lds r24, %[iv0]\n\t" "sts %[t], r24\n\t" "lds r24, %[iv0]+1\n\t" "sts %[t]+1, r24\n\t"  \
    "lds r26, %[t]+2\n\t" "lds r27, %[t]+3\n\t" "movw r30, r26\n\t"  \
    "lds r24, %[iv0]+2\n\t" "add r26, r24\n\t" "lds r24, %[iv0]+3\n\t" "adc r27, r24\n\t"  \
    "sts %[t]+2, r26\n\t" "sts %[t]+3, r27\n\t"  \
    "in r24, 0x2B\n\t" "sbrc r24, %[bit]\n\t" "rjmp 20b\n\t"  \
    "lds r24, %[iv0]\n\t" "lds r25, %[add0]\n\t" "add r24, r25\n\t" "sts %[iv0], r24\n\t"  \
    "lds r24, %[iv0]+1\n\t" "lds r25, %[add0]+1\n\t" "adc r24, r25\n\t" "sts %[iv0]+1, r24\n\t"  \
    "lds r24, %[iv0]+2\n\t" "lds r25, %[add0]+2\n\t" "adc r24, r25\n\t" "sts %[iv0]+2, r24\n\t"  \
    "lds r24, %[iv0]+3\n\t" "lds r25, %[add0]+3\n\t" "adc r24, r25\n\t" "sts %[iv0]+3, r24\n\t"  \
    "rjmp 20b\n\t"  \
    "11: pop r31\n\t" "pop r30\n\t" "pop r27\n\t" "pop r26\n\t" "pop r25\n\t" "pop r24\n\t" "out __SREG__, r24\n\t" "pop r24\n\t" "jmp __vector_step_general_" #K "\n\t"  \
    "__step_fill_" #K ":\n\t" "lds r30, %[qp]\n\t" "lds r31, %[qp]+1\n\t" "ldd r25, Z+" XS(SEG_O_FL) "\n\t" "sbrc r25, 3\n\t" "rjmp 9f\n\t" "ldd r26, Z+" XS(SEG_O_CNT) "\n\t" "ldd r27, Z+" XS(SEG_O_CNT) "+1\n\t" "sbiw r26, 1\n\t" "sbic 0x1E, %[bb]\n\t" "rjmp 5f\n\t"  \
    FILL_BLOCK("1", "4", "14", "bb")  \
    "rjmp 6f\n\t"  \
    "5:\n\t"  \
    FILL_BLOCK("0", "3", "13", "bit")  \
    "6: in r24, 0x2A\n\t" "ori r24, %[stg]\n\t" "out 0x2A, r24\n\t"  \
    "adiw r30, " XS(SEG_SIZE) "\n\t" "lds r24, %[next]\n\t" "inc r24\n\t" "cpi r24, " XS(SLOTS) "\n\t" "brne 7f\n\t" "clr r24\n\t" "ldi r30, lo8(%[q0])\n\t" "ldi r31, hi8(%[q0])\n\t"  \
    "7: sts %[next], r24\n\t" "sts %[qp], r30\n\t" "sts %[qp]+1, r31\n\t" "ldi r24, 1\n\t" "ret\n\t"  \
    "9: ldi r24, 0\n\t" "ret\n\t"  \
    :: [l0] "i"(&stepper_rt[K].b[0].left), [iv0] "i"(&stepper_rt[K].b[0].iv),    \
       [add0] "i"(&stepper_rt[K].b[0].add), [dir0] "i"(&stepper_rt[K].b[0].dir),  \
       [l1] "i"(&stepper_rt[K].b[1].left), [iv1] "i"(&stepper_rt[K].b[1].iv),    \
       [add1] "i"(&stepper_rt[K].b[1].add), [dir1] "i"(&stepper_rt[K].b[1].dir),  \
       [next] "i"(&stepper_rt[K].next), [head] "i"(&stepper_rt[K].head),         \
       [qp] "i"(&stepper_rt[K].qp), [cur] "i"(&stepper_rt[K].cur),               \
       [dirpin] "i"(&stepper_rt[K].dirpin), [late] "i"(&stepper_rt[K].late),     \
       [t] "i"(&stepper_rt[K].t), [q0] "i"(&stepper_rt[K].q[0]),                 \
       [ocr] "i"(&OCR##N##A), [tcnt] "i"(&TCNT##N), [tccrc] "i"(&TCCR##N##C),   \
       [bit] "I"(K), [bb] "I"(K + 3),                                           \
       [stg] "M"(1 << K),                                                       \
       [tifr_a] "I"(TIFR_A), [tifr_b] "I"(TIFR_B), [bit_a] "I"(AX), [bit_b] "I"(BX)); \
}

/* After the steps: stage one block (the first axis that runs fast with
 * nothing staged and a fast segment queued; __step_fill_K copies it, or
 * returns r24 = 0 for a slow one and the next axis is tried): one copy per
 * interrupt at most, after every edge is programmed, and none while the
 * estop input is asserted (INT4 waits for it).  Called with r24-r27,
 * r30-r31 free. */
void __step_post(void) __attribute__((naked, used, externally_visible));
void __step_post(void)
{
    __asm__ __volatile__(
    "in r24, 0x1E\n\t" "in r25, 0x2A\n\t" "com r25\n\t" "and r24, r25\n\t"
    "sbrs r24, 0\n\t" "rjmp 1f\n\t" "lds r30, %[n0]\n\t" "lds r31, %[h0]\n\t" "cp r30, r31\n\t" "breq 1f\n\t"
    "call __step_fill_0\n\t" "tst r24\n\t" "brne 9f\n\t"
    "1: in r24, 0x1E\n\t" "in r25, 0x2A\n\t" "com r25\n\t" "and r24, r25\n\t"
    "sbrs r24, 1\n\t" "rjmp 2f\n\t" "lds r30, %[n1]\n\t" "lds r31, %[h1]\n\t" "cp r30, r31\n\t" "breq 2f\n\t"
    "call __step_fill_1\n\t" "tst r24\n\t" "brne 9f\n\t"
    "2: in r24, 0x1E\n\t" "in r25, 0x2A\n\t" "com r25\n\t" "and r24, r25\n\t"
    "sbrs r24, 2\n\t" "rjmp 9f\n\t" "lds r30, %[n2]\n\t" "lds r31, %[h2]\n\t" "cp r30, r31\n\t" "breq 9f\n\t"
    "jmp __step_fill_2\n\t"
    "9: ret\n\t"
    :: [n0] "i"(&stepper_rt[0].next), [h0] "i"(&stepper_rt[0].head),
       [n1] "i"(&stepper_rt[1].next), [h1] "i"(&stepper_rt[1].head),
       [n2] "i"(&stepper_rt[2].next), [h2] "i"(&stepper_rt[2].head));
}

/* the rising edge at tick tk + 1, at least `lead` ticks ahead; checked
 * after the write too (a missed 16-bit compare costs a timer period) */
static inline __attribute__((always_inline)) uint8_t program_rise(struct axis_rt *a, const struct tregs *r,
                                                                  uint16_t tk, uint8_t lead)
{
    uint8_t late = 0;
    uint16_t now = *r->tcnt;
    if ((int16_t)(tk - now) < (int16_t)lead) {
        tk = now + lead;
        late = 1;
    }
    *r->ocr = tk;
    now = *r->tcnt;
    if ((int16_t)(now - tk) >= 0 && !(*r->tifr & OCF)) {
        *r->ocr = now + 3;
        late = 1;
    }
    a->late += late;
    return late;
}

/* end the pulse that rose at tick `rise`, once it is STEP_PULSE_TICKS long:
 * FOCnA toggles the pin as a compare match would (no flag, no interrupt) */
static inline __attribute__((always_inline)) void end_pulse(const struct tregs *r, uint16_t rise)
{
    while ((int16_t)(*r->tcnt - rise) < STEP_PULSE_TICKS)
        ;
    *r->tccrc = FOC;
}

/* the next step of a slow segment (48-bit sums); 1 when it is FAR or more
 * after the current one (then WAIT compares lead to it) */
static uint8_t slow_advance(struct axis_rt *a)
{
    struct blk *b = rt_run(a);
    uint64_t T = ((uint64_t)a->th << 32) | a->t;
    uint64_t I = ((uint64_t)a->ivh << 32) | b->iv;
    int64_t A = ((int64_t)a->addh << 32) | (uint32_t)b->add;
    uint32_t cur = (uint32_t)(T >> 16);
    T += I;
    I += A;
    a->t = (uint32_t)T;
    a->th = (uint16_t)(T >> 32);
    b->iv = (uint32_t)I;
    a->ivh = (uint16_t)(I >> 32);
    uint32_t nxt = (uint32_t)(T >> 16);
    if (nxt - cur < FAR)
        return 0;
    a->wtarget = nxt;
    a->wcp = cur + WAIT_STEP;
    return 1;
}

/* take segment s, anchored at board tick `anchor` (its first step comes one
 * interval later); returns the tick of that first step */
static uint32_t load_exact(struct axis_rt *a, const struct seg *s, uint32_t anchor)
{
    uint64_t I = ((uint64_t)s->ivh << 32) | s->iv;
    int64_t A = ((int64_t)s->addh << 32) | (uint32_t)s->add;
    uint64_t T = ((uint64_t)anchor << 16) + I;
    struct blk *b = rt_run(a);
    I += A;
    a->t = (uint32_t)T;
    a->th = (uint16_t)(T >> 32);
    b->iv = (uint32_t)I;
    a->ivh = (uint16_t)(I >> 32);
    b->add = s->add;
    a->addh = s->addh;
    b->left = s->count - 1;
    a->slow = s->flags & SEG_SLOW;
    return (uint32_t)(T >> 16);
}

/* forget the block staged for axis k (GPIOR1 bit k): staging took its
 * segment's slot (`next` is past it), so give the slot back */
static void unstage(uint8_t k)
{
    if (GPIOR1 & _BV(k)) {
        struct axis_rt *a = &stepper_rt[k];
        GPIOR1 &= ~_BV(k);
        rt_set_next(a, a->next == 0 ? SLOTS - 1 : a->next - 1);
    }
}

/* the fast-path bit of axis k (GPIOR0 bit k), and the constant-rate bit of
 * its running block (GPIOR2 bit k + 3 * block: add = 0, the fast path skips
 * iv += add) */
static void set_fast(uint8_t k, uint8_t on)
{
    struct axis_rt *a = &stepper_rt[k];
    uint8_t cb = _BV(k + 3 * a->cur);
    if (on) {
        if (rt_run(a)->add == 0)
            GPIOR2 |= cb;
        else
            GPIOR2 &= ~cb;
        GPIOR0 |= _BV(k);
    } else {
        GPIOR0 &= ~_BV(k);
        unstage(k);             /* staged only while fast */
    }
}

static inline __attribute__((always_inline)) void step_general(uint8_t k)
{
    struct axis_rt *a = &stepper_rt[k];
    struct blk *b = rt_run(a);
    const struct tregs *r = &TR[k];
    if (a->mode == RT_WAIT) {
        if (a->wtarget - a->wcp < FAR) {        /* near: arm the rising edge */
            *r->tccra = COM_TOGGLE;
            a->mode = RT_STEP;
            program_rise(a, r, (uint16_t)a->wtarget - 1, 4);
            set_fast(k, !a->slow);
        } else {
            a->wcp += WAIT_STEP;
            *r->ocr = (uint16_t)a->wcp - 1;
        }
        return;
    }
    /* a rising edge happened, on the tick after the compare value */
    uint16_t rise = *r->ocr + 1;
    if (a->halt) {                              /* cancelled after it rose: this pulse is the last */
        a->halt = 0;
        goto stop;
    }
    uint8_t far = 0, lead = 4, dir = 0;
    if (b->left) {
        b->left--;
        if (a->slow) {
            far = slow_advance(a);
        } else {
            a->t += b->iv;
            b->iv += b->add;
        }
    } else {
        unstage(k);                             /* taken from the ring here */
        uint8_t i = a->next;
        if (i == a->head) {                     /* nothing more: stop after this pulse */
stop:
            end_pulse(r, rise);
            *r->tccra = 0;
            *r->timsk &= ~OCIE;
            a->mode = RT_IDLE;
            a->event |= EV_EMPTY;
            wake = 1;
            set_fast(k, 0);
            return;
        }
        const struct seg *s = &a->q[i];
        rt_set_next(a, slot_next(i));
        uint8_t lvl = s->flags & SEG_DIRPIN;
        if (lvl != a->dirpin) {
            a->dirpin = lvl;
            dir = 1;
            lead = DIR_SETUP_TICKS;
        }
        if (s->flags & SEG_SLOW) {
            /* the anchor is this rising edge: its full tick from the clock */
            uint32_t c = board_clock();
            uint32_t anchor = c - (uint16_t)((uint16_t)c - (uint16_t)(a->t >> 16));
            uint32_t first = load_exact(a, s, anchor);
            if (first - anchor >= FAR) {
                far = 1;
                a->wtarget = first;
                a->wcp = anchor + WAIT_STEP;
            }
        } else {                                /* anchor = the tick of this edge (fraction dropped) */
            a->t = (a->t & 0xFFFF0000UL) + s->iv;
            b->iv = s->iv + s->add;
            b->add = s->add;
            b->left = s->count - 1;
            a->slow = 0;
        }
    }
    end_pulse(r, rise);
    if (dir) {
        if (a->dirpin)
            PORTA |= _BV(k);
        else
            PORTA &= ~_BV(k);
    }
    if (far) {
        *r->tccra = 0;
        a->mode = RT_WAIT;
        *r->ocr = (uint16_t)a->wcp - 1;
        set_fast(k, 0);
        return;
    }
    program_rise(a, r, (uint16_t)(a->t >> 16) - 1, lead);
    set_fast(k, !a->slow);
}

#define STEP_GENERAL(K)                                                         \
void __vector_step_general_##K(void) __attribute__((signal, used, externally_visible)); \
void __vector_step_general_##K(void) { step_general(K); }

#define TIFR_1 _SFR_IO_ADDR(TIFR1)
#define TIFR_3 _SFR_IO_ADDR(TIFR3)
#define TIFR_4 _SFR_IO_ADDR(TIFR4)
STEP_FAST(0, 1, TIMER1_COMPA_vect, TIFR_1, 1, TIFR_3, 2, TIFR_4)
STEP_FAST(1, 3, TIMER3_COMPA_vect, TIFR_3, 0, TIFR_1, 2, TIFR_4)
STEP_FAST(2, 4, TIMER4_COMPA_vect, TIFR_4, 0, TIFR_1, 1, TIFR_3)
STEP_GENERAL(0)
STEP_GENERAL(1)
STEP_GENERAL(2)

/* start an idle axis on the segment in slot `next`, anchored at `anchor`
 * (interrupts disabled; the caller checked the first step is at least
 * START_MARGIN_TICKS ahead) */
void board_step_start(uint8_t k, uint32_t anchor)
{
    struct axis_rt *a = &stepper_rt[k];
    const struct tregs *r = &TR[k];
    uint8_t i = a->next;
    if (i == a->head)
        return;
    const struct seg *s = &a->q[i];
    rt_set_next(a, slot_next(i));
    uint8_t lvl = s->flags & SEG_DIRPIN;
    if (lvl != a->dirpin) {
        a->dirpin = lvl;
        board_dir(k, lvl ? 1 : 0);
    }
    set_fast(k, 0);
    a->cur = 0;                 /* block A runs, nothing staged */
    GPIOR0 &= ~_BV(k + 3);
    uint32_t first = load_exact(a, s, anchor);
    a->halt = 0;
    uint32_t now = board_clock();
    if (first - now >= FAR) {
        *r->tccra = 0;
        a->mode = RT_WAIT;
        a->wtarget = first;
        a->wcp = now + WAIT_STEP;
        *r->ocr = (uint16_t)a->wcp - 1;
    } else {
        *r->tccra = COM_TOGGLE;
        a->mode = RT_STEP;
        *r->ocr = (uint16_t)first - 1;
    }
    *r->tifr = OCF;
    *r->timsk |= OCIE;
    set_fast(k, a->mode == RT_STEP && !a->slow);
}

uint8_t board_step_risen(uint8_t k)
{
    return (*TR[k].tifr & OCF) ? 1 : 0;
}

uint8_t board_step_snapshot(uint8_t k, uint16_t *left, uint8_t *next)
{
    struct axis_rt *a = &stepper_rt[k];
    volatile uint8_t *tifr = TR[k].tifr;
    __asm__ __volatile__("" : "+e"(a), "+e"(tifr));     /* addresses first: the section is loads only */
    uint8_t s = SREG;
    cli();
    uint8_t cur = a->cur, nx = a->next, mode = a->mode, f = *tifr, staged = GPIOR1;
    uint16_t l0 = a->b[0].left, l1 = a->b[1].left;
    __asm__ __volatile__("" ::: "memory");
    SREG = s;
    *left = cur ? l1 : l0;
    *next = (staged & _BV(k)) ? (nx == 0 ? SLOTS - 1 : nx - 1) : nx;   /* as if the staged slot were not taken */
    return mode == RT_WAIT || (mode == RT_STEP && !(f & OCF));
}

/* no step of the running segment after the one programmed (interrupts disabled) */
void board_step_cut(uint8_t k)
{
    rt_run(&stepper_rt[k])->left = 0;
    set_fast(k, 0);             /* and nothing staged: the general handler takes what follows */
}

/* stopping an axis at once, first its compare output (the time-critical
 * part: the estop handler does it for every axis before anything else):
 * 0 = disconnected, the programmed edge will not come; 1 = a pulse has
 * risen, its interrupt ends it and stops; 2 = the axis was idle */
static inline __attribute__((always_inline)) uint8_t cancel_pin(uint8_t k)
{
    struct axis_rt *a = &stepper_rt[k];
    const struct tregs *r = &TR[k];
    if (a->mode == RT_IDLE)
        return 2;
    if (a->mode == RT_STEP && (*r->tifr & OCF))
        return 1;               /* rose: its interrupt ends the pulse */
    *r->tccra = 0;
    if (a->mode == RT_STEP && (*r->tifr & OCF)) {
        *r->tccra = COM_TOGGLE; /* rose just now */
        return 1;
    }
    return 0;
}

/* then its state, as cancel_pin left the output */
static inline __attribute__((always_inline)) uint8_t cancel_state(uint8_t k, uint8_t pin)
{
    struct axis_rt *a = &stepper_rt[k];
    set_fast(k, 0);
    if (pin == 2)
        return 0;
    if (pin == 1) {
        a->halt = 1;            /* its interrupt (the general handler) stops after this pulse */
        return 1;
    }
    *TR[k].timsk &= ~OCIE;
    a->mode = RT_IDLE;
    rt_run(a)->left++;          /* the programmed step did not happen (the count of steps made stays right) */
    a->event |= EV_EMPTY;
    return 0;
}

uint8_t board_step_cancel(uint8_t k) { return cancel_state(k, cancel_pin(k)); }

/* the estop input: stop pulsing at once (inline, no calls: the compare
 * units are disconnected within a few dozen cycles); the main loop latches
 * the fault */
ISR(INT4_vect)
{
    uint8_t p0 = cancel_pin(0), p1 = cancel_pin(1), p2 = cancel_pin(2);
    cancel_state(0, p0);
    cancel_state(1, p1);
    cancel_state(2, p2);
    estop_edge = 1;
    wake = 1;
}

/* ------------------------------------------------------------ init, idle */

void board_idle(void)
{
    static uint32_t seen_ms;
    cli();
    while (rx_head == rx_tail && millis == seen_ms && !wake) {
        sleep_enable();
        sei();
        sleep_cpu();            /* any interrupt wakes; the step interrupts come back here */
        sleep_disable();
        cli();
    }
    seen_ms = millis;
    sei();
}

uint8_t board_wake_take(void)
{
    uint8_t s = SREG;
    cli();
    uint8_t w = wake;
    wake = 0;
    SREG = s;
    return w;
}

void board_init(void)
{
    /* outputs low before they are driven */
    PORTB &= ~(_BV(PB5) | _BV(PB7));
    DDRB |= _BV(PB5) | _BV(PB7);
    PORTE &= ~_BV(PE3);
    DDRE |= _BV(PE3);
    PORTH &= ~_BV(PH3);
    DDRH |= _BV(PH3);
    PORTA &= ~0x07;
    DDRA |= 0x07;
    PORTC = (PORTC & ~0x07) | (ENABLE_ACTIVE_HIGH ? 0 : 0x07);
    DDRC |= 0x07;
    /* estop: input with pull-up, interrupt on the falling edge */
    DDRE &= ~_BV(PE4);
    PORTE |= _BV(PE4);
    EICRB = (EICRB & ~(_BV(ISC40) | _BV(ISC41))) | _BV(ISC41);
    EIFR = _BV(INTF4);
    EIMSK |= _BV(INT4);

    /* UART0 115200 8N1, interrupt driven */
    /* U2X before UBRR: the chip does not care, but simavr derives its byte
     * time when UBRR is written and would otherwise run the receiver at half
     * speed (its 64-byte FIFO then overflows on frames above ~116 bytes) */
    UCSR0A = _BV(U2X0);
    UBRR0H = 0;
    UBRR0L = BAUD_UBRR;
    UCSR0C = _BV(UCSZ01) | _BV(UCSZ00);
    UCSR0B = _BV(RXEN0) | _BV(TXEN0) | _BV(RXCIE0);

    /* initial clock (EEPROM "CK" + high half): lets a simulation start near the wrap */
    if (eeprom_read_byte((uint8_t *)0) == 'C' && eeprom_read_byte((uint8_t *)1) == 'K')
        tick_base = (uint32_t)(eeprom_read_byte((uint8_t *)2) | ((uint16_t)eeprom_read_byte((uint8_t *)3) << 8)) << 16;

    /* timers 1, 3, 4 (steps) and 5 (millisecond tick): normal mode, clk/8, started together */
    GTCCR = _BV(TSM) | _BV(PSRSYNC);
    TCCR1A = TCCR3A = TCCR4A = TCCR5A = 0;
    TCNT1 = TCNT3 = TCNT4 = TCNT5 = 0;
    TIFR1 = TIFR3 = TIFR4 = TIFR5 = 0xFF;
    TCCR1B = _BV(CS11);
    TCCR3B = _BV(CS31);
    TCCR4B = _BV(CS41);
    TCCR5B = _BV(CS51);
    GTCCR = 0;
    OCR5A = MS_TICKS - 1;
    TIMSK5 = _BV(OCIE5A);
    GPIOR0 = 0;                 /* the step interrupts' fast-path bits */
    GPIOR1 = 0;                 /* staged blocks, block switches to finish */
    GPIOR2 = 0;                 /* constant-rate bits of the blocks */
    set_sleep_mode(SLEEP_MODE_IDLE);
}
