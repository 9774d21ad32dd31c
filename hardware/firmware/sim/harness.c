/* delta-sim: the Main-board firmware on a simulated ATmega2560 (simavr).
 *
 *   delta-sim FIRMWARE.elf [--log EDGES.txt] [--stats STATS.json]
 *             [--error-rate P] [--drop-rate P] [--seed N]
 *             [--estop-at SECONDS] [--estop-for SECONDS] [--clock-start TICKS]
 *             [--fast] [--duration SECONDS]
 *
 * UART0 is bridged to a fresh pseudo-terminal at the real byte rate
 * (115200 baud, 10 bits a byte, both directions); its path is the first line
 * on stdout, as JSON: {"port": "/dev/pts/N", ...}.  Every STEP, DIR and
 * ENABLE edge (and the estop input) goes to the edge log with its CPU cycle
 * (the test oracle: it never crosses the link).  Simulated time is locked to
 * wall time (never ahead of it), so the link and the board clock run as on
 * the real board; --fast drops the lock (benchmarks without a host).
 * SIGINT/SIGTERM flush the log and exit 0.  SIGUSR1 asserts the estop input,
 * SIGUSR2 releases it; stdin lines "estop 1" / "estop 0" do the same.
 *
 * Edge log, one event a line ("#" lines are comments):
 *   C <axis> <cycle>                timer of the axis started: tick 0 at that cycle
 *   S <axis> <level> <tick> <cycle>  STEP edge; tick = (cycle - C) / 8, exact for
 *                                    output-compare edges (cycle - C - 8 tick < 8)
 *   D <axis> <level> <tick> <cycle>  DIR;  E ... ENABLE;  X - <level> <tick> <cycle> estop input
 * Ticks count from the board's clock start (add --clock-start for the board's
 * 32-bit clock, which wraps).
 */
#define _GNU_SOURCE
#include <errno.h>
#include <fcntl.h>
#include <inttypes.h>
#include <pty.h>
#include <signal.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <termios.h>
#include <time.h>
#include <unistd.h>

#include "sim_avr.h"
#include "sim_elf.h"
#include "sim_irq.h"
#include "sim_interrupts.h"
#include "sim_cycle_timers.h"
#include "avr_ioport.h"
#include "avr_uart.h"
#include "avr_eeprom.h"
#include "avr_timer.h"

#define F_CPU 16000000ULL
#define PRESCALE 8
#define BAUD 115200.0
#define POLL_CYCLES 16000            /* 1 ms: pty, stdin, wall-clock lock */
#define NVEC 64

static volatile sig_atomic_t stop_flag, estop_request = -1;

struct wire {                        /* one direction of the link, with fault injection */
    double error_rate, drop_rate;
    uint64_t rng;
    uint64_t corrupted, dropped, bytes;
};

static struct {
    avr_t *avr;
    int master;
    FILE *log;
    uint64_t c0[3];                  /* cycle of tick 0 of each axis timer */
    int started[3];
    int level[16];
    uint8_t rxq[8192];
    size_t rxn, rxi;
    uint8_t txq[4096];
    size_t txn;
    struct wire up, down;            /* host -> board, board -> host */
    uint64_t next_rx;
    int fast;
    struct timespec wall0;
    uint64_t cyc0;
    double estop_at, estop_for;
    int estop_level;
    avr_irq_t *estop_irq;
    uint64_t clock_start;
    /* interrupt profile */
    uint64_t vec_cycles[NVEC], vec_count[NVEC], vec_start[NVEC], vec_max[NVEC], vec_max_at[NVEC];
    double duration;
    pid_t ppid;
} H;

enum { PIN_STEP = 0, PIN_DIR = 3, PIN_EN = 6, PIN_ESTOP = 9 };

static uint64_t rnd(uint64_t *s)     /* xorshift64* */
{
    *s ^= *s >> 12;
    *s ^= *s << 25;
    *s ^= *s >> 27;
    return *s * 2685821657736338717ULL;
}

static double unit(uint64_t *s) { return (rnd(s) >> 11) * (1.0 / 9007199254740992.0); }

/* apply the link faults to one byte; returns -1 when it is dropped */
static int wire_pass(struct wire *w, uint8_t b)
{
    w->bytes++;
    if (w->drop_rate > 0 && unit(&w->rng) < w->drop_rate) {
        w->dropped++;
        return -1;
    }
    if (w->error_rate > 0 && unit(&w->rng) < w->error_rate) {
        w->corrupted++;
        b ^= 1u << (rnd(&w->rng) % 8);
    }
    return b;
}

static uint64_t tick_of(int axis, uint64_t cycle)
{
    if (!H.started[axis])
        return 0;
    return (cycle - H.c0[axis]) / PRESCALE;
}

static void pin_changed(struct avr_irq_t *irq, uint32_t value, void *param)
{
    int id = (int)(intptr_t)param;
    int v = value & 1;
    if (H.level[id] == v)
        return;                      /* simavr notifies twice per timer edge */
    H.level[id] = v;
    if (!H.log)
        return;
    uint64_t c = H.avr->cycle;
    static const char kind[] = "SSSDDDEEEX";
    int axis = id < PIN_ESTOP ? id % 3 : -1;
    int clk = axis < 0 ? 0 : (id < PIN_DIR ? axis : 0);
    if (axis >= 0)
        fprintf(H.log, "%c %d %d %" PRIu64 " %" PRIu64 "\n", kind[id], axis, v, tick_of(clk, c), c);
    else
        fprintf(H.log, "X - %d %" PRIu64 " %" PRIu64 "\n", v, tick_of(0, c), c);
}

/* tick 0 of each step timer: the firmware starts them at boot, well within
 * their first period, so simavr's cycle of the last overflow is the start */
static void find_timer_starts(avr_t *avr)
{
    static const char names[3] = {'1', '3', '4'};
    for (avr_io_t *io = avr->io_port; io; io = io->next) {
        if (!io->kind || strcmp(io->kind, "timer"))
            continue;
        avr_timer_t *t = (avr_timer_t *)io;
        for (int k = 0; k < 3; k++)
            if (t->name == names[k] && t->tov_cycles) {
                H.started[k] = 1;
                H.c0[k] = t->tov_base % t->tov_cycles;
                if (H.log)
                    fprintf(H.log, "C %d %" PRIu64 "\n", k, H.c0[k]);
            }
    }
}

/* --trace-ocr: every OCRnA write of the step timers (debugging) */
static void ocr_write(struct avr_t *avr, avr_io_addr_t addr, uint8_t v, void *param)
{
    int axis = (int)(intptr_t)param;
    if (H.log)
        fprintf(H.log, "O %d %u %" PRIu64 " %" PRIu64 "\n", axis, avr->data[addr] | (avr->data[addr + 1] << 8),
                tick_of(axis, avr->cycle), avr->cycle);
}

/* FOCnA, which simavr 1.6 does not model: in the non-PWM modes a 1 written to
 * FOCnA (bit 7 of TCCRnC) forces a compare match on the waveform generator —
 * OCnA set, cleared or toggled as its COMnA bits say — without setting OCFnA
 * or raising an interrupt (ATmega2560 datasheet, "Force Output Compare").
 * The firmware ends every STEP pulse this way.  The toggle is simavr's own
 * (it reads the pin's port latch, which simavr keeps equal to the output). */
static const struct { avr_io_addr_t tccra, tccrc, port; int bit; char timer; } FOC_AXES[3] = {
    {0x80, 0x82, 0x25, 5, '1'}, {0x90, 0x92, 0x2E, 3, '3'}, {0xA0, 0xA2, 0x102, 3, '4'}};
static avr_irq_t *foc_out[3];

static void foc_write(struct avr_t *avr, avr_io_addr_t addr, uint8_t v, void *param)
{
    int k = (int)(intptr_t)param;
    avr->data[addr] = v & 0x1F;       /* the FOC bits are strobes: they read as 0 */
    if (!(v & 0x80))
        return;
    int com = avr->data[FOC_AXES[k].tccra] >> 6;
    int pin = (avr->data[FOC_AXES[k].port] >> FOC_AXES[k].bit) & 1;
    if (com)
        avr_raise_irq(foc_out[k], AVR_IOPORT_OUTPUT | (com == 1 ? !pin : com == 3));
}

static void foc_init(avr_t *avr)
{
    for (int k = 0; k < 3; k++) {
        foc_out[k] = avr_io_getirq(avr, AVR_IOCTL_TIMER_GETIRQ(FOC_AXES[k].timer), TIMER_IRQ_OUT_COMP + 0);
        avr_register_io_write(avr, FOC_AXES[k].tccrc, foc_write, (void *)(intptr_t)k);
    }
}

static void uart_out(struct avr_irq_t *irq, uint32_t value, void *param)
{
    int b = wire_pass(&H.down, (uint8_t)value);
    if (b < 0)
        return;
    if (H.txn == sizeof H.txq) {     /* host not reading: drop like a UART would overrun */
        H.down.dropped++;
        return;
    }
    H.txq[H.txn++] = (uint8_t)b;
}

static void flush_tx(void)
{
    size_t off = 0;
    while (off < H.txn) {
        ssize_t n = write(H.master, H.txq + off, H.txn - off);
        if (n <= 0)
            break;                   /* nobody has the slave open: discard */
        off += n;
    }
    H.txn = 0;
}

/* the estop input is driven as an external level: simavr re-applies the
 * internal pull-up on every PORTE write (STEP2 is PE3) unless told so */
static void set_estop(int asserted)
{
    H.estop_level = asserted;
    avr_ioport_external_t ext = {.name = 'E', .mask = 1 << 4, .value = asserted ? 0 : 1 << 4};
    avr_ioctl(H.avr, AVR_IOCTL_IOPORT_SET_EXTERNAL('E'), &ext);
    avr_raise_irq(H.estop_irq, asserted ? 0 : 1);
}

static double wall_now(void)
{
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (t.tv_sec - H.wall0.tv_sec) + (t.tv_nsec - H.wall0.tv_nsec) * 1e-9;
}

/* never let simulated time run ahead of wall time */
static void lock_to_wall(uint64_t cycle)
{
    if (H.fast)
        return;
    double ahead = (double)(cycle - H.cyc0) / F_CPU - wall_now();
    if (ahead > 0.05)
        ahead = 0.05;               /* the loop checks its signals at least this often */
    if (ahead > 0.0002) {
        struct timespec d = {(time_t)ahead, (long)((ahead - (time_t)ahead) * 1e9)};
        nanosleep(&d, 0);
    }
}

static void sleep_cb(avr_t *avr, avr_cycle_count_t how_long) { lock_to_wall(avr->cycle + how_long); }

static void read_stdin(void)
{
    static char line[256];
    static size_t n;
    char buf[256];
    ssize_t r = read(0, buf, sizeof buf);
    for (ssize_t i = 0; i < r; i++) {
        if (buf[i] != '\n') {
            if (n < sizeof line - 1)
                line[n++] = buf[i];
            continue;
        }
        line[n] = 0;
        n = 0;
        if (!strcmp(line, "estop 1"))
            estop_request = 1;
        else if (!strcmp(line, "estop 0"))
            estop_request = 0;
        else if (!strcmp(line, "quit"))
            stop_flag = 1;
    }
}

/* host -> board: one byte per byte time at the real baud rate */
static volatile int uart_xoff;        /* simavr's receive FIFO is full: hold the line */

static void uart_xoff_cb(struct avr_irq_t *irq, uint32_t value, void *param)
{
    uart_xoff = 1;
}

static void uart_xon_cb(struct avr_irq_t *irq, uint32_t value, void *param)
{
    uart_xoff = 0;
}

static avr_cycle_count_t rx_pump(struct avr_t *avr, avr_cycle_count_t when, void *param)
{
    avr_irq_t *in = (avr_irq_t *)param;
    if (uart_xoff)                   /* like a USB-serial bridge's FIFO: wait, lose nothing */
        return when + (avr_cycle_count_t)(F_CPU * 10 / BAUD);
    while (H.rxi < H.rxn) {
        int b = wire_pass(&H.up, H.rxq[H.rxi++]);
        if (b >= 0) {
            avr_raise_irq(in, (uint8_t)b);
            return when + (avr_cycle_count_t)(F_CPU * 10 / BAUD);
        }
    }
    H.rxi = H.rxn = 0;
    return 0;                        /* the poll restarts it */
}

static avr_cycle_count_t poll_cb(struct avr_t *avr, avr_cycle_count_t when, void *param)
{
    avr_irq_t *in = (avr_irq_t *)param;
    if (H.rxi == H.rxn) {
        ssize_t n = read(H.master, H.rxq, sizeof H.rxq);
        if (n > 0) {
            H.rxi = 0;
            H.rxn = n;
            avr_cycle_timer_register(avr, 1, rx_pump, in);
        }
    }
    flush_tx();
    read_stdin();
    double t = (double)avr->cycle / F_CPU;
    if (H.estop_at >= 0 && t >= H.estop_at) {
        set_estop(1);
        H.estop_at = -1;
        if (H.estop_for > 0)
            H.estop_for = t + H.estop_for;
    } else if (H.estop_for > 0 && H.estop_at < 0 && H.estop_level && t >= H.estop_for) {
        set_estop(0);
        H.estop_for = 0;
    }
    if (estop_request >= 0) {
        set_estop(estop_request);
        estop_request = -1;
    }
    if (H.duration > 0 && t >= H.duration)
        stop_flag = 1;
    if (getppid() != H.ppid)
        stop_flag = 1;               /* the process that started it died: end too, never leak */
    lock_to_wall(avr->cycle);
    return when + POLL_CYCLES;
}

static void vec_running(struct avr_irq_t *irq, uint32_t value, void *param)
{
    int v = (int)(intptr_t)param;
    if (value)
        H.vec_start[v] = H.avr->cycle;
    else if (H.vec_start[v]) {
        uint64_t n = H.avr->cycle - H.vec_start[v];
        H.vec_cycles[v] += n;
        H.vec_count[v]++;
        if (n > H.vec_max[v]) {
            H.vec_max[v] = n;
            H.vec_max_at[v] = H.avr->cycle;
        }
        H.vec_start[v] = 0;
    }
}

/* --profile: sample the program counter every PROFILE_CYCLES cycles */
#define PROFILE_CYCLES 37
static uint32_t *prof;
static avr_cycle_count_t prof_cb(struct avr_t *avr, avr_cycle_count_t when, void *param)
{
    prof[(avr->pc >> 1) & 0x1FFFF]++;
    return when + PROFILE_CYCLES;
}

static void write_profile(const char *path)
{
    FILE *f = fopen(path, "w");
    if (!f)
        return;
    for (uint32_t i = 0; i < 0x20000; i++)
        if (prof[i])
            fprintf(f, "%x %u\n", i * 2, prof[i]);
    fclose(f);
}

static void on_signal(int s)
{
    if (s == SIGUSR1)
        estop_request = 1;
    else if (s == SIGUSR2)
        estop_request = 0;
    else
        stop_flag = 1;
}

/* simavr's warnings, at most LOG_LIMIT of them: a firmware gone astray can
 * make one per instruction, and a full stderr pipe would block the harness
 * (then it could not even act on SIGTERM) */
#define LOG_LIMIT 40
static unsigned long log_dropped;

static void quiet_logger(avr_t *avr, const int level, const char *fmt, va_list ap)
{
    static unsigned n;
    if (level > LOG_WARNING)
        return;
    if (n++ >= LOG_LIMIT) {
        log_dropped++;
        return;
    }
    fprintf(stderr, "simavr: ");
    vfprintf(stderr, fmt, ap);
}

static void write_stats(const char *path)
{
    FILE *f = fopen(path, "w");
    if (!f)
        return;
    fprintf(f, "{\"cycles\": %" PRIu64 ", \"f_cpu\": %llu, \"sim_s\": %.6f,\n", H.avr->cycle, F_CPU,
            (double)H.avr->cycle / F_CPU);
    fprintf(f, " \"link\": {\"to_board\": {\"bytes\": %" PRIu64 ", \"corrupted\": %" PRIu64 ", \"dropped\": %" PRIu64 "},"
               " \"to_host\": {\"bytes\": %" PRIu64 ", \"corrupted\": %" PRIu64 ", \"dropped\": %" PRIu64 "}},\n",
            H.up.bytes, H.up.corrupted, H.up.dropped, H.down.bytes, H.down.corrupted, H.down.dropped);
    fprintf(f, " \"vectors\": {");
    int first = 1;
    for (int v = 0; v < NVEC; v++)
        if (H.vec_count[v]) {
            fprintf(f, "%s\"%d\": {\"count\": %" PRIu64 ", \"cycles\": %" PRIu64 ", \"max\": %" PRIu64
                       ", \"max_at\": %" PRIu64 "}", first ? "" : ", ", v, H.vec_count[v], H.vec_cycles[v],
                    H.vec_max[v], H.vec_max_at[v]);
            first = 0;
        }
    fprintf(f, "}}\n");
    fclose(f);
}

static void usage(void)
{
    fprintf(stderr, "usage: delta-sim FIRMWARE.elf [--log FILE] [--stats FILE] [--error-rate P] "
                    "[--drop-rate P] [--seed N] [--estop-at S] [--estop-for S] [--clock-start TICKS] "
                    "[--fast] [--duration S]\n");
    exit(2);
}

int main(int argc, char **argv)
{
    int trace_ocr = 0;
    const char *elf = 0, *log_path = 0, *stats_path = 0, *ram_path = 0, *prof_path = 0;
    uint64_t seed = 1;
    H.estop_at = -1;
    for (int i = 1; i < argc; i++) {
        const char *a = argv[i];
        const char *v = i + 1 < argc ? argv[i + 1] : 0;
        if (!strcmp(a, "--fast")) { H.fast = 1; continue; }
        if (a[0] != '-') { elf = a; continue; }
        if (!v) usage();
        i++;
        if (!strcmp(a, "--log")) log_path = v;
        else if (!strcmp(a, "--stats")) stats_path = v;
        else if (!strcmp(a, "--error-rate")) H.up.error_rate = H.down.error_rate = atof(v);
        else if (!strcmp(a, "--drop-rate")) H.up.drop_rate = H.down.drop_rate = atof(v);
        else if (!strcmp(a, "--seed")) seed = strtoull(v, 0, 0);
        else if (!strcmp(a, "--estop-at")) H.estop_at = atof(v);
        else if (!strcmp(a, "--estop-for")) H.estop_for = atof(v);
        else if (!strcmp(a, "--clock-start")) H.clock_start = strtoull(v, 0, 0);
        else if (!strcmp(a, "--duration")) H.duration = atof(v);
        else if (!strcmp(a, "--dump-ram")) ram_path = v;
        else if (!strcmp(a, "--profile")) prof_path = v;
        else if (!strcmp(a, "--trace-ocr")) { trace_ocr = atoi(v); }
        else usage();
    }
    if (!elf)
        usage();
    if (H.up.error_rate < 0 || H.up.error_rate >= 1 || H.up.drop_rate < 0 || H.up.drop_rate >= 1) {
        fprintf(stderr, "delta-sim: --error-rate and --drop-rate must be in [0, 1)\n");
        return 2;
    }
    if (H.clock_start & 0xFFFF || H.clock_start >> 32) {
        fprintf(stderr, "delta-sim: --clock-start must be a multiple of 65536 below 2^32\n");
        return 2;
    }
    H.up.rng = 0x9E3779B97F4A7C15ULL ^ (2 * seed + 1);
    H.down.rng = 0xD1B54A32D192ED03ULL ^ (2 * seed + 2);
    avr_global_logger_set(quiet_logger);

    elf_firmware_t fw;
    memset(&fw, 0, sizeof fw);
    if (elf_read_firmware(elf, &fw)) {
        fprintf(stderr, "delta-sim: cannot read %s\n", elf);
        return 1;
    }
    if (!fw.mmcu[0] || !fw.frequency) {
        strcpy(fw.mmcu, "atmega2560");
        fw.frequency = F_CPU;
    }
    avr_t *avr = avr_make_mcu_by_name(fw.mmcu);
    if (!avr) {
        fprintf(stderr, "delta-sim: simavr has no core %s\n", fw.mmcu);
        return 1;
    }
    avr_init(avr);
    avr->log = LOG_WARNING;
    avr_load_firmware(avr, &fw);
    avr->frequency = F_CPU;
    avr->sleep = sleep_cb;
    H.avr = avr;

    if (H.clock_start) {             /* the firmware reads "CK" + the clock's high half at boot */
        uint8_t ee[4] = {'C', 'K', (uint8_t)(H.clock_start >> 16), (uint8_t)(H.clock_start >> 24)};
        avr_eeprom_desc_t d = {.ee = ee, .offset = 0, .size = 4};
        avr_ioctl(avr, AVR_IOCTL_EEPROM_SET, &d);
    }

    if (log_path) {
        H.log = fopen(log_path, "w");
        if (!H.log) {
            fprintf(stderr, "delta-sim: cannot write %s: %s\n", log_path, strerror(errno));
            return 1;
        }
        setvbuf(H.log, 0, _IOFBF, 1 << 20);
        fprintf(H.log, "# delta-sim edge log 1: f_cpu %llu prescaler %d clock_start %" PRIu64 "\n", F_CPU,
                PRESCALE, H.clock_start);
    }

    /* pins: STEP (timer outputs), DIR, ENABLE, estop */
    static const struct { char port; int bit; } pins[10] = {
        {'B', 5}, {'E', 3}, {'H', 3}, {'A', 0}, {'A', 1}, {'A', 2}, {'C', 0}, {'C', 1}, {'C', 2}, {'E', 4}};
    for (int i = 0; i < 10; i++) {
        avr_irq_t *irq = avr_io_getirq(avr, AVR_IOCTL_IOPORT_GETIRQ(pins[i].port), pins[i].bit);
        avr_irq_register_notify(irq, pin_changed, (void *)(intptr_t)i);
    }
    H.estop_irq = avr_io_getirq(avr, AVR_IOCTL_IOPORT_GETIRQ('E'), 4);
    foc_init(avr);
    H.level[PIN_ESTOP] = 1;
    set_estop(0);                    /* released: the pull-up holds it high */
    if (trace_ocr) {
        avr_register_io_write(avr, 0x88, ocr_write, (void *)0);   /* OCR1AL */
        avr_register_io_write(avr, 0x98, ocr_write, (void *)1);   /* OCR3AL */
        avr_register_io_write(avr, 0xA8, ocr_write, (void *)2);   /* OCR4AL */
    }
    for (int v = 1; v < NVEC; v++) {
        avr_irq_t *irq = avr_get_interrupt_irq(avr, v);
        if (irq)
            avr_irq_register_notify(irq + AVR_INT_IRQ_RUNNING, vec_running, (void *)(intptr_t)v);
    }

    /* UART0 <-> pty */
    uint32_t flags = 0;
    avr_ioctl(avr, AVR_IOCTL_UART_GET_FLAGS('0'), &flags);
    flags &= ~(AVR_UART_FLAG_STDIO | AVR_UART_FLAG_POLL_SLEEP);
    avr_ioctl(avr, AVR_IOCTL_UART_SET_FLAGS('0'), &flags);
    avr_irq_t *uirq_in = avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_INPUT);
    avr_irq_t *uirq_out = avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUTPUT);
    avr_irq_register_notify(uirq_out, uart_out, 0);
    avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUT_XOFF), uart_xoff_cb, 0);
    avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUT_XON), uart_xon_cb, 0);
    int slave;
    char name[256];
    if (openpty(&H.master, &slave, name, 0, 0) < 0) {
        perror("delta-sim: openpty");
        return 1;
    }
    struct termios t;
    tcgetattr(slave, &t);
    cfmakeraw(&t);
    tcsetattr(slave, TCSANOW, &t);
    fcntl(H.master, F_SETFL, fcntl(H.master, F_GETFL) | O_NONBLOCK);
    fcntl(0, F_SETFL, fcntl(0, F_GETFL) | O_NONBLOCK);
    /* keep `slave` open: the master then never reads EIO between host connections */

    avr_cycle_timer_register(avr, POLL_CYCLES, poll_cb, uirq_in);
    if (prof_path) {
        prof = calloc(0x20000, sizeof *prof);
        avr_cycle_timer_register(avr, PROFILE_CYCLES, prof_cb, 0);
    }

    /* no SA_RESTART: a signal ends a blocking call, so the loop sees stop_flag */
    struct sigaction sa;
    memset(&sa, 0, sizeof sa);
    sa.sa_handler = on_signal;
    sigemptyset(&sa.sa_mask);
    sigaction(SIGINT, &sa, 0);
    sigaction(SIGTERM, &sa, 0);
    sigaction(SIGUSR1, &sa, 0);
    sigaction(SIGUSR2, &sa, 0);
    signal(SIGPIPE, SIG_IGN);
    H.ppid = getppid();
    /* boot (the firmware enables its UART within a few ms) before the host may talk */
    clock_gettime(CLOCK_MONOTONIC, &H.wall0);
    H.cyc0 = avr->cycle;
    int state = cpu_Running;
    while (avr->cycle < F_CPU / 50 && state != cpu_Done && state != cpu_Crashed)
        state = avr_run(avr);

    find_timer_starts(avr);
    for (int k = 0; k < 3; k++)
        if (!H.started[k]) {
            fprintf(stderr, "delta-sim: step timer %d did not start: is this the delta firmware?\n", k);
            return 1;
        }

    printf("{\"port\": \"%s\", \"pid\": %d, \"f_cpu\": %llu, \"clock_hz\": %llu, \"clock_start\": %" PRIu64 "}\n",
           name, (int)getpid(), F_CPU, F_CPU / PRESCALE, H.clock_start);
    fflush(stdout);

    while (!stop_flag && state != cpu_Done && state != cpu_Crashed)
        state = avr_run(avr);
    if (H.log)
        fclose(H.log);
    if (stats_path)
        write_stats(stats_path);
    if (prof_path)
        write_profile(prof_path);
    if (ram_path) {                  /* debugging: the SRAM at exit (addresses as avr-nm prints them) */
        FILE *f = fopen(ram_path, "wb");
        if (f) {
            fwrite(avr->data, 1, avr->ramend + 1, f);
            fclose(f);
        }
    }
    if (log_dropped)
        fprintf(stderr, "delta-sim: %lu more simavr warnings not shown\n", log_dropped);
    if (state == cpu_Crashed) {
        fprintf(stderr, "delta-sim: the firmware crashed at cycle %" PRIu64 "\n", avr->cycle);
        return 1;
    }
    return 0;
}
