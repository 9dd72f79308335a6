"""C sources of the test and measurement harness (not part of the firmware proper).

- ``loop.c``: a closed loop (LPV plant driven by a xorshift32 stream, the controller in the
  loop) printing every step's status, u and xhat as hex bit patterns, so that runs on different
  targets compare exactly; ``plat_*`` is the only target-specific part.
- ``platform_host.c``, ``platform_cortexm.c`` (vector table, .data copy, .bss zeroing, FPU on
  for the M4F, ARM semihosting, SysTick instruction counting under QEMU ``-icount``),
  ``platform_avr.c`` (USART0, PB0 marker around the step for the simavr runner),
  ``cortexm.ld``; ``simavr_runner.c`` (a host program on libsimavr that counts exact cycles
  between the PB0 edges and forwards the UART), ``bench.c`` (host time per step),
  ``fuzz.c`` (records from stdin, for the sanitizer build), ``batch.c`` (ctypes helpers),
  ``minimal.c`` (the smallest program that uses the step: what flash/RAM are measured on).
"""

PLATFORM_H = r"""/* Target abstraction of the tubempc test harness (generated). */
#ifndef TUBEMPC_PLATFORM_H
#define TUBEMPC_PLATFORM_H
#include <stdint.h>
void plat_init(void);
void plat_puts(const char *s);
void plat_mark_start(void);
uint32_t plat_mark_stop(void); /* target ticks of the marked interval, 0 if not measured */
void plat_exit(int code);
#endif
"""

PLATFORM_HOST_C = r"""/* Host platform of the tubempc harness (generated). */
#include <stdio.h>
#include <stdlib.h>
#include "platform.h"
void plat_init(void) {}
void plat_puts(const char *s) { fputs(s, stdout); }
void plat_mark_start(void) {}
uint32_t plat_mark_stop(void) { return 0u; }
void plat_exit(int code) { fflush(stdout); exit(code); }
"""

PLATFORM_CORTEXM_C = r"""/* Bare-metal Cortex-M platform of the tubempc harness (generated):
 * QEMU mps2-an385 (M3) and mps2-an386 (M4F). Semihosting prints and exits;
 * SysTick counts time, which under
 * QEMU -icount shift=10 is a deterministic instruction count (not cycles: QEMU does not model
 * the pipeline, and DWT CYCCNT reads 0). */
#include <stdint.h>
#include "platform.h"

extern uint32_t _sidata, _sdata, _edata, _sbss, _ebss, _estack;
int main(void);
void Reset_Handler(void);
void Fault_Handler(void);

#define SYST_CSR (*(volatile uint32_t *)0xE000E010u)
#define SYST_RVR (*(volatile uint32_t *)0xE000E014u)
#define SYST_CVR (*(volatile uint32_t *)0xE000E018u)
#define SCB_CPACR (*(volatile uint32_t *)0xE000ED88u)

static int semihost(int op, const void *arg)
{
    register int r0 __asm__("r0") = op;
    register const void *r1 __asm__("r1") = arg;
    __asm__ __volatile__("bkpt 0xAB" : "+r"(r0) : "r"(r1) : "memory");
    return r0;
}

__attribute__((section(".isr_vector"), used))
const uintptr_t tmpc_vectors[16] = {
    (uintptr_t)&_estack, (uintptr_t)Reset_Handler, (uintptr_t)Fault_Handler,
    (uintptr_t)Fault_Handler, (uintptr_t)Fault_Handler, (uintptr_t)Fault_Handler,
    (uintptr_t)Fault_Handler, 0, 0, 0, 0, (uintptr_t)Fault_Handler, (uintptr_t)Fault_Handler,
    0, (uintptr_t)Fault_Handler, (uintptr_t)Fault_Handler};

void Reset_Handler(void)
{
    uint32_t *src = &_sidata, *dst = &_sdata;
    while (dst < &_edata) {
        *dst++ = *src++;
    }
    for (dst = &_sbss; dst < &_ebss; ++dst) {
        *dst = 0u;
    }
#if defined(__ARM_FP)
    SCB_CPACR |= (0xFu << 20); /* CP10, CP11 full access: the FPU of the M4F */
    __asm__ __volatile__("dsb\n\tisb" ::: "memory");
#endif
    plat_exit(main());
}

void Fault_Handler(void)
{
    plat_puts("FAULT\n");
    plat_exit(99);
}

void plat_init(void)
{
    SYST_RVR = 0x00FFFFFFu;
    SYST_CVR = 0u;
    SYST_CSR = 5u; /* enable, processor clock, no interrupt */
}

void plat_puts(const char *s) { (void)semihost(0x04, s); } /* SYS_WRITE0 */

static uint32_t tmpc_mark;
void plat_mark_start(void) { tmpc_mark = SYST_CVR; }
uint32_t plat_mark_stop(void)
{
    uint32_t now = SYST_CVR;
    return (tmpc_mark - now) & 0x00FFFFFFu; /* SysTick counts down */
}

void plat_exit(int code)
{
    uint32_t block[2];
    block[0] = 0x20026u; /* ADP_Stopped_ApplicationExit */
    block[1] = (uint32_t)code;
    (void)semihost(0x20, block); /* SYS_EXIT_EXTENDED */
    for (;;) {
    }
}
"""

CORTEXM_LD = r"""/* Linker script of the tubempc harness on QEMU mps2 (generated).
 * Code and const tables in the code memory at 0, data and stack in SRAM at 0x20000000. */
ENTRY(Reset_Handler)
MEMORY
{
    FLASH (rx) : ORIGIN = 0x00000000, LENGTH = 0x00400000
    RAM (rwx)  : ORIGIN = 0x20000000, LENGTH = 0x00040000
}
_estack = ORIGIN(RAM) + LENGTH(RAM);
SECTIONS
{
    .isr_vector : { KEEP(*(.isr_vector)) } > FLASH
    .text : { *(.text*) *(.rodata*) . = ALIGN(4); } > FLASH
    .ARM.exidx : { *(.ARM.exidx*) } > FLASH
    _sidata = LOADADDR(.data);
    .data : { _sdata = .; *(.data*) . = ALIGN(4); _edata = .; } > RAM AT > FLASH
    .bss (NOLOAD) : { _sbss = .; *(.bss*) *(COMMON) . = ALIGN(4); _ebss = .; } > RAM
    end = _ebss;
}
"""

PLATFORM_AVR_C = r"""/* ATmega328P platform of the tubempc harness (generated):
 * USART0 at 111 kbaud, PB0 high during the step
 * (the simavr runner counts the exact cycles between the edges). */
#include <avr/io.h>
#include <avr/interrupt.h>
#include <avr/sleep.h>
#include "platform.h"

void plat_init(void)
{
    UBRR0H = 0;
    UBRR0L = 8;
    UCSR0A = 0;
    UCSR0B = (uint8_t)(1u << TXEN0);
    UCSR0C = (uint8_t)((1u << UCSZ01) | (1u << UCSZ00));
    DDRB |= 1u;
    PORTB &= (uint8_t)~1u;
}

void plat_puts(const char *s)
{
    while (*s) {
        while (!(UCSR0A & (1u << UDRE0))) {
        }
        UCSR0A |= (uint8_t)(1u << TXC0); /* clear: TXC0 then tells when this byte is out */
        UDR0 = (uint8_t)*s++;
    }
}

void plat_mark_start(void) { PORTB |= 1u; }
uint32_t plat_mark_stop(void)
{
    PORTB &= (uint8_t)~1u;
    return 0u;
}

void plat_exit(int code)
{
    (void)code;
    while (!(UCSR0A & (1u << TXC0))) {
    }
    cli();
    sleep_enable();
    sleep_cpu(); /* simavr ends the run: sleeping with interrupts off */
    for (;;) {
    }
}
"""

# Load the ELF named by argv[1] into a libsimavr ATmega328P at 16 MHz with the UART's stdio and
# poll-sleep flags cleared: shared by the loop runner below and the HIL bridge (_c_uart.py).
SIMAVR_LOAD_C = r"""    memset(&fw, 0, sizeof fw);
    if (elf_read_firmware(argv[1], &fw) != 0) {
        fprintf(stderr, "cannot read %s\n", argv[1]);
        return 2;
    }
    avr = avr_make_mcu_by_name("atmega328p");
    if (!avr) {
        fprintf(stderr, "libsimavr has no atmega328p\n");
        return 2;
    }
    avr_init(avr);
    avr->log = 0;
    avr_load_firmware(avr, &fw);
    avr->frequency = 16000000;
    avr_ioctl(avr, AVR_IOCTL_UART_GET_FLAGS('0'), &flags);
    flags &= ~(uint32_t)(AVR_UART_FLAG_STDIO | AVR_UART_FLAG_POOL_SLEEP); /* no usleep per poll */
    avr_ioctl(avr, AVR_IOCTL_UART_SET_FLAGS('0'), &flags);
"""

SIMAVR_RUNNER_C = r"""/* Host program: run an ATmega328P ELF in libsimavr at 16 MHz,
 * forward USART0 to stdout and print the exact cycle count of every PB0 high pulse
 * as "M <cycles>" after the run. */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "sim_avr.h"
#include "sim_elf.h"
#include "sim_irq.h"
#include "avr_uart.h"
#include "avr_ioport.h"

#define MAX_MARKS 100000
static avr_t *avr;
static uint64_t rise, marks[MAX_MARKS];
static unsigned n_marks;
static int level;

static void uart_cb(struct avr_irq_t *irq, uint32_t value, void *param)
{
    (void)irq; (void)param;
    putchar((int)(value & 0xFFu));
}

static void pin_cb(struct avr_irq_t *irq, uint32_t value, void *param)
{
    (void)irq; (void)param;
    if (value && !level) {
        rise = avr->cycle;
    } else if (!value && level && n_marks < MAX_MARKS) {
        marks[n_marks++] = avr->cycle - rise;
    }
    level = value ? 1 : 0;
}

int main(int argc, char **argv)
{
    elf_firmware_t fw;
    uint32_t flags = 0;
    uint64_t max_cycles;
    unsigned i;
    int state = cpu_Running;
    if (argc < 2) {
        fprintf(stderr, "usage: %s firmware.elf [max_cycles]\n", argv[0]);
        return 2;
    }
    max_cycles = (argc > 2) ? strtoull(argv[2], 0, 10) : 4000000000ull;
""" + SIMAVR_LOAD_C + r"""
    avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUTPUT),
                            uart_cb, NULL);
    avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_IOPORT_GETIRQ('B'), 0), pin_cb, NULL);
    while (state != cpu_Done && state != cpu_Crashed && avr->cycle < max_cycles) {
        state = avr_run(avr);
    }
    fflush(stdout);
    for (i = 0; i < n_marks; ++i) {
        printf("M %llu\n", (unsigned long long)marks[i]);
    }
    printf("CYCLES %llu\n", (unsigned long long)avr->cycle);
    return state == cpu_Done ? 0 : 3;
}
"""

BENCH_C = r"""/* Host benchmark (generated):
 * nanoseconds per tmpc_step over a closed loop, best of 7. */
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <time.h>
#include "tubempc.h"
#include "tubempc_data.h"
#include "scenario.h"

static double now_ns(void)
{
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (double)t.tv_sec * 1e9 + (double)t.tv_nsec;
}

int main(void)
{
    static tmpc_real ys[TMPC_BENCH_STEPS][TMPC_NY], lams[TMPC_BENCH_STEPS][TMPC_NV];
    static tmpc_real xs[TMPC_BENCH_STEPS][TMPC_NX];
    tmpc_state st;
    tmpc_real u[TMPC_NU];
    volatile tmpc_real sink = 0;
    double best = 1e300;
    int rep, k, n_ok = 0;
    /* record the loop's inputs once, then time the controller alone on them */
    scenario_record(TMPC_BENCH_STEPS, ys, lams, xs);
    for (rep = 0; rep < 7; ++rep) {
        double t0, t1;
        tmpc_init(&st, scenario_xhat0);
        t0 = now_ns();
        for (k = 0; k < TMPC_BENCH_STEPS; ++k) {
            n_ok += tmpc_step(&st, ys[k], lams[k], u) == TMPC_OK;
            sink += u[0];
        }
        t1 = now_ns();
        if ((t1 - t0) / TMPC_BENCH_STEPS < best) {
            best = (t1 - t0) / TMPC_BENCH_STEPS;
        }
    }
    printf("ns_per_step %.3f ok %d of %d\n", best, n_ok, 7 * TMPC_BENCH_STEPS);
    (void)sink;
    return 0;
}
"""

FUZZ_C = r"""/* Fuzz driver (generated): stdin is a stream of records, each TMPC_NY + TMPC_NV raw
 * tmpc_real values (y, lam); one step per record, printing status and u in hex. */
#include <stdio.h>
#include <string.h>
#include "tubempc.h"

static void put_hex(const tmpc_real *v)
{
    unsigned char b[sizeof(tmpc_real)];
    unsigned i;
    memcpy(b, v, sizeof b);
    for (i = sizeof b; i > 0; --i) {
        printf("%02x", b[i - 1]);
    }
}

int main(void)
{
    tmpc_state st;
    tmpc_real rec[TMPC_NY + TMPC_NV], u[TMPC_NU], z[TMPC_NX + TMPC_NU];
    tmpc_real p[TMPC_NP] = {0}; /* the laws' point: xhat, or (xhat, r) in the tracking family */
    unsigned m;
    tmpc_init(&st, 0);
    while (fread(rec, sizeof(tmpc_real), TMPC_NY + TMPC_NV, stdin) == TMPC_NY + TMPC_NV) {
        int status = tmpc_step(&st, rec, rec + TMPC_NY, u);
        printf("%d %u", status, (unsigned)st.stage);
        for (m = 0; m < TMPC_NU; ++m) {
            putchar(' ');
            put_hex(&u[m]);
        }
        putchar('\n');
    }
    /* the pointer checks must hold too */
    if (tmpc_step(0, rec, rec, u) != TMPC_BAD_INPUT
        || tmpc_step(&st, 0, rec, u) != TMPC_BAD_INPUT
        || tmpc_step(&st, rec, 0, u) != TMPC_BAD_INPUT
        || tmpc_step(&st, rec, rec, 0) != TMPC_BAD_INPUT
        || tmpc_law(0u, p, z) != TMPC_BAD_INPUT) {
        return 1;
    }
    return 0;
}
"""

BATCH_C = r"""/* ctypes helpers of the host build (generated):
 * the law at many points in one call. */
#include "tubempc.h"

int tmpc_law_batch(unsigned stage, long n, const tmpc_real *xs, tmpc_real *us, int *status,
                   int *region)
{
    long i;
    for (i = 0; i < n; ++i) {
        /* the laws' point: xhat, or (xhat, r) in the tracking family (TMPC_NP values) */
        status[i] = tmpc_law(stage, xs + i * TMPC_NP, us + i * TMPC_NU);
        region[i] = tmpc_locate(stage, xs + i * TMPC_NP);
    }
    return 0;
}

long tmpc_sizeof_state(void) { return (long)sizeof(tmpc_state); }
"""

MINIMAL_C = r"""/* The smallest program that runs the step (generated):
 * flash and RAM are measured on it. */
#include "tubempc.h"

volatile tmpc_real tmpc_io[TMPC_NY + TMPC_NV + TMPC_NU];
static tmpc_state tmpc_st;

int main(void)
{
    tmpc_real y[TMPC_NY], lam[TMPC_NV], u[TMPC_NU];
    unsigned i;
    tmpc_init(&tmpc_st, 0);
    for (;;) {
        for (i = 0; i < TMPC_NY; ++i) {
            y[i] = tmpc_io[i];
        }
        for (i = 0; i < TMPC_NV; ++i) {
            lam[i] = tmpc_io[TMPC_NY + i];
        }
        if (tmpc_step(&tmpc_st, y, lam, u) == TMPC_BAD_INPUT) {
            break;
        }
        for (i = 0; i < TMPC_NU; ++i) {
            tmpc_io[TMPC_NY + TMPC_NV + i] = u[i];
        }
    }
    return 0;
}
"""
