/* simavr harness of flyinghand_sym: runs an ATmega2560 firmware in simavr and measures it.
 *
 * Bench mode (default): the firmware reads its input bytes from GPIOR2 (this harness answers each read
 * with the next byte of stdin), writes 1 to GPIOR0 just before a call and 2 just after it, and writes
 * its result bytes to GPIOR1. For every call the harness prints one line:
 *   call <n> cycles <cycles between the markers> stack <peak stack bytes in the call> out <hex bytes>
 * UART mode (--uart): runs for --cycles N cycles, feeds the ADC channels given with --adc CH=MILLIVOLTS
 * (converted as the datasheet converts, ADC = 1024 V_in / V_ref: simavr's own scale is 1023),
 * and copies UART0 output to stdout. --rx FILE feeds UART0's receiver: one line per burst, "<cycle> <hex
 * bytes>", each burst's bytes queued from that cycle on, in order, as simavr's receive FIFO takes them
 * (its XON / XOFF), which hands them to the firmware at the baud rate the firmware set. --ticks FILE writes
 * one line "<cycle> <cycles> <GPIOR1>" per tick the firmware marks (1 then 2 written to GPIOR0; GPIOR1 as
 * the firmware left it at the end marker).
 * Lock-step mode (--lockstep, with --uart): the run advances on request. Each stdin line
 *   step <cycle> <mV ch0> <mV ch1> <mV ch2> <mV ch3> <hex bytes for UART0's receiver, or ->
 * sets the four ADC inputs, queues the bytes and runs the firmware up to that cycle, then prints one line
 *   out <cycle> <duty>... <port>... <hex UART0 output or -> <n ticks> (<start> <cycles> <GPIOR1>)...
 * with, for each --pwm TCCR:COMBIT:OCR:PORT:BIT (hexadecimal data addresses) the channel's duty in 0..255
 * (its compare register while the timer drives the pin, else 0 or 255 from the pin's port bit), the value
 * of each --port ADDR, what UART0 sent and the ticks the firmware marked since the last step. "quit" ends
 * the run. --vcc MV sets the supply and the ADC's references (5000 by default). The firmware's idle sleep is not throttled to the wall clock (simavr's default): the run goes
 * as fast as simavr can. --eeprom FILE loads the EEPROM's 4,096 bytes from FILE when it exists (else it
 * starts erased, 0xFF) and writes them back to FILE at the run's end (under a temporary name, renamed):
 * the board's EEPROM across runs, as across a real board's resets.
 */
#define _POSIX_C_SOURCE 200809L
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <simavr/sim_avr.h>
#include <simavr/sim_elf.h>
#include <simavr/sim_io.h>
#include <simavr/avr_eeprom.h>
#include <simavr/avr_uart.h>
#include <simavr/avr_adc.h>

#define GPIOR0_ADDR 0x3E
#define GPIOR1_ADDR 0x4A
#define GPIOR2_ADDR 0x4B
#define SPL_ADDR 0x5D
#define SPH_ADDR 0x5E

static unsigned char *in_buf;
static size_t in_len, in_pos;
static int in_call;
static avr_cycle_count_t t_start;
static unsigned sp_start, sp_min;
static unsigned long n_calls;
static int pending_line;

static unsigned sp_get(avr_t *avr) { return avr->data[SPL_ADDR] | (avr->data[SPH_ADDR] << 8); }

static void marker_write(avr_t *avr, avr_io_addr_t addr, uint8_t v, void *param) {
  (void)addr; (void)param;
  avr->data[GPIOR0_ADDR] = v;
  if (v == 1) {
    if (pending_line) printf("\n");
    t_start = avr->cycle;
    sp_start = sp_min = sp_get(avr);
    in_call = 1;
  } else if (v == 2 && in_call) {
    in_call = 0;
    printf("call %lu cycles %llu stack %u out", n_calls++, (unsigned long long)(avr->cycle - t_start),
           sp_start - sp_min);
    pending_line = 1;
  }
}

static void data_write(avr_t *avr, avr_io_addr_t addr, uint8_t v, void *param) {
  (void)addr; (void)param;
  avr->data[GPIOR1_ADDR] = v;
  printf(" %02x", v);
}

static uint8_t data_read(avr_t *avr, avr_io_addr_t addr, void *param) {
  (void)avr; (void)addr; (void)param;
  return in_pos < in_len ? in_buf[in_pos++] : 0xFF;
}

/* UART mode: the receiver's bursts and the tick markers */
static unsigned long long *rx_at;   /* cycle from which burst k may be sent */
static unsigned char *rx_bytes;     /* all bursts' bytes, in order */
static size_t *rx_end;              /* end of burst k in rx_bytes */
static size_t rx_n, rx_k, rx_pos;
static int rx_xon = 1;
static FILE *ticks;
/* lock-step mode: what the firmware sent and the ticks it marked since the last step */
static int lockstep;
static unsigned char *tx_buf;
static size_t tx_len, tx_cap;
static unsigned long long *tk_buf;
static size_t tk_len, tk_cap;

static avr_cycle_count_t tick_start;
static int in_tick;

static void uart_xon(struct avr_irq_t *irq, uint32_t value, void *param) { (void)irq; (void)value; (void)param; rx_xon = 1; }
static void uart_xoff(struct avr_irq_t *irq, uint32_t value, void *param) { (void)irq; (void)value; (void)param; rx_xon = 0; }

static void tick_write(avr_t *avr, avr_io_addr_t addr, uint8_t v, void *param) {
  (void)addr; (void)param;
  avr->data[GPIOR0_ADDR] = v;
  if (v == 1) { tick_start = avr->cycle; in_tick = 1; }
  else if (v == 2 && in_tick && lockstep) {
    in_tick = 0;
    if (tk_len + 3 > tk_cap) tk_buf = realloc(tk_buf, (tk_cap = tk_cap ? 2 * tk_cap : 96) * sizeof *tk_buf);
    tk_buf[tk_len++] = tick_start;
    tk_buf[tk_len++] = avr->cycle - tick_start;
    tk_buf[tk_len++] = avr->data[GPIOR1_ADDR];
  } else if (v == 2 && in_tick) {
    in_tick = 0;
    fprintf(ticks, "%llu %llu %u\n", (unsigned long long)tick_start, (unsigned long long)(avr->cycle - tick_start),
            (unsigned)avr->data[GPIOR1_ADDR]);
  }
}

static int read_rx(const char *path) {
  FILE *fp = fopen(path, "r");
  if (!fp) return -1;
  size_t cap = 256, bcap = 4096, nb = 0, lcap = 0;
  rx_at = malloc(cap * sizeof *rx_at); rx_end = malloc(cap * sizeof *rx_end); rx_bytes = malloc(bcap);
  char *line = NULL;
  ssize_t got;
  while ((got = getline(&line, &lcap, fp)) > 0) {
    unsigned long long at;
    int off = 0;
    if (sscanf(line, "%llu %n", &at, &off) != 1) { free(line); fclose(fp); return -1; }
    const char *hex = line + off;
    size_t len = strcspn(hex, "\r\n");
    if (len == 0 || len % 2) { free(line); fclose(fp); return -1; }
    if (rx_n == cap) { cap *= 2; rx_at = realloc(rx_at, cap * sizeof *rx_at); rx_end = realloc(rx_end, cap * sizeof *rx_end); }
    while (nb + len / 2 > bcap) rx_bytes = realloc(rx_bytes, bcap *= 2);
    for (size_t i = 0; i < len; i += 2) {
      unsigned b;
      if (sscanf(hex + i, "%2x", &b) != 1) { free(line); fclose(fp); return -1; }
      rx_bytes[nb++] = (unsigned char)b;
    }
    rx_at[rx_n] = at;
    rx_end[rx_n++] = nb;
  }
  free(line);
  fclose(fp);
  return 0;
}

static void uart_out(struct avr_irq_t *irq, uint32_t value, void *param) {
  (void)irq; (void)param;
  if (!lockstep) { putchar((int)(value & 0xFF)); return; }
  if (tx_len == tx_cap) tx_buf = realloc(tx_buf, tx_cap = tx_cap ? 2 * tx_cap : 256);
  tx_buf[tx_len++] = (unsigned char)value;
}

static void no_throttle(avr_t *avr, avr_cycle_count_t how_long) { (void)avr; (void)how_long; }

/* The ADC as the datasheet converts: ADC = 1024 V_in / V_ref (rounded down, at most 1023). simavr scales by
 * 1023 and takes whole millivolts: it gets the smallest that gives the datasheet's count. */
static uint32_t adc_in(double mv, unsigned ref_mv) {
  double n = mv <= 0 ? 0 : (mv >= ref_mv ? 1023 : (double)(long)(mv * 1024.0 / ref_mv));
  if (n > 1023) n = 1023;
  long v = (long)(n * ref_mv / 1023.0);
  while ((v * 1023L) / (long)ref_mv < (long)n) ++v;
  return (uint32_t)v;
}

struct pwm_ch { unsigned tccr, com_bit, ocr, port, bit; };

#define EEPROM_BYTES 4096
static const char *eeprom_path;

/* the EEPROM from eeprom_path, when it exists: 0 done (or nothing to load), 2 a bad file */
static int eeprom_load(avr_t *avr) {
  if (!eeprom_path) return 0;
  FILE *fh = fopen(eeprom_path, "rb");
  if (!fh) return 0;
  static uint8_t buf[EEPROM_BYTES];
  size_t n = fread(buf, 1, sizeof buf, fh);
  int extra = fgetc(fh) != EOF;
  fclose(fh);
  if (n != sizeof buf || extra) { fprintf(stderr, "--eeprom %s: not %d bytes\n", eeprom_path, EEPROM_BYTES); return 2; }
  avr_eeprom_desc_t d = {.ee = buf, .offset = 0, .size = sizeof buf};
  /* simavr 1.6's EEPROM ioctls return -1 when done and -2 for a bad request */
  if (avr_ioctl(avr, AVR_IOCTL_EEPROM_SET, &d) == -2) { fprintf(stderr, "--eeprom: simavr refused the load\n"); return 2; }
  return 0;
}

/* the EEPROM to eeprom_path (a temporary file renamed over it): 0 done, 3 not written */
static int eeprom_save(avr_t *avr) {
  if (!eeprom_path) return 0;
  static uint8_t buf[EEPROM_BYTES];
  avr_eeprom_desc_t d = {.ee = buf, .offset = 0, .size = sizeof buf};
  if (avr_ioctl(avr, AVR_IOCTL_EEPROM_GET, &d) == -2) { fprintf(stderr, "--eeprom: simavr refused the read\n"); return 3; }
  char tmp[4096];
  snprintf(tmp, sizeof tmp, "%s.partial", eeprom_path);
  FILE *fh = fopen(tmp, "wb");
  if (!fh || fwrite(buf, 1, sizeof buf, fh) != sizeof buf || fclose(fh) != 0 || rename(tmp, eeprom_path) != 0) {
    fprintf(stderr, "--eeprom %s: cannot write it\n", eeprom_path);
    return 3;
  }
  return 0;
}

int main(int argc, char **argv) {
  const char *fw = NULL, *rx_path = NULL, *ticks_path = NULL;
  int uart = 0, n_adc = 0, i;
  unsigned long long max_cycles = 0;
  int adc_ch[16];
  double adc_mv[16];
  struct pwm_ch pwm[8];
  unsigned ports[8];
  int n_pwm = 0, n_port = 0;
  unsigned vcc_mv = 5000; /* mV: the Mega 2560 runs at 5 V */
  for (i = 1; i < argc; ++i) {
    if (!strcmp(argv[i], "--uart")) uart = 1;
    else if (!strcmp(argv[i], "--cycles") && i + 1 < argc) max_cycles = strtoull(argv[++i], NULL, 10);
    else if (!strcmp(argv[i], "--rx") && i + 1 < argc) rx_path = argv[++i];
    else if (!strcmp(argv[i], "--ticks") && i + 1 < argc) ticks_path = argv[++i];
    else if (!strcmp(argv[i], "--lockstep")) lockstep = 1;
    else if (!strcmp(argv[i], "--eeprom") && i + 1 < argc) eeprom_path = argv[++i];
    else if (!strcmp(argv[i], "--vcc") && i + 1 < argc) vcc_mv = (unsigned)strtoul(argv[++i], NULL, 10);
    else if (!strcmp(argv[i], "--pwm") && i + 1 < argc && n_pwm < 8) {
      struct pwm_ch *c = &pwm[n_pwm++];
      if (sscanf(argv[++i], "%x:%x:%x:%x:%x", &c->tccr, &c->com_bit, &c->ocr, &c->port, &c->bit) != 5) {
        fprintf(stderr, "bad --pwm (TCCR:COMBIT:OCR:PORT:BIT, hexadecimal)\n"); return 2;
      }
    } else if (!strcmp(argv[i], "--port") && i + 1 < argc && n_port < 8) {
      if (sscanf(argv[++i], "%x", &ports[n_port++]) != 1) { fprintf(stderr, "bad --port (hexadecimal)\n"); return 2; }
    }
    else if (!strcmp(argv[i], "--adc") && i + 1 < argc && n_adc < 16) {
      if (sscanf(argv[++i], "%d=%lf", &adc_ch[n_adc], &adc_mv[n_adc]) != 2) { fprintf(stderr, "bad --adc\n"); return 2; }
      n_adc++;
    } else fw = argv[i];
  }
  if (!fw) {
    fprintf(stderr, "usage: %s [--uart --cycles N --adc CH=MV --rx FILE --ticks FILE] firmware.elf < input\n", argv[0]);
    return 2;
  }
  if (rx_path && read_rx(rx_path) != 0) { fprintf(stderr, "cannot read --rx %s (lines: cycle hexbytes)\n", rx_path); return 2; }
  if (ticks_path && !(ticks = fopen(ticks_path, "w"))) { fprintf(stderr, "cannot write --ticks %s\n", ticks_path); return 2; }
  elf_firmware_t f;
  memset(&f, 0, sizeof f);
  if (elf_read_firmware(fw, &f) != 0) { fprintf(stderr, "cannot read %s\n", fw); return 2; }
  avr_t *avr = avr_make_mcu_by_name("atmega2560");
  if (!avr) { fprintf(stderr, "simavr has no atmega2560\n"); return 2; }
  avr_init(avr);
  avr->frequency = 16000000;
  avr->log = 0;
  avr->vcc = avr->avcc = avr->aref = vcc_mv;
  avr_load_firmware(avr, &f);
  if (eeprom_load(avr) != 0) return 2;
  if (!uart) {
    size_t cap = 4096;
    in_buf = malloc(cap);
    for (;;) {
      size_t n = fread(in_buf + in_len, 1, cap - in_len, stdin);
      in_len += n;
      if (n == 0) break;
      if (in_len == cap) in_buf = realloc(in_buf, cap *= 2);
    }
    avr_register_io_write(avr, GPIOR0_ADDR, marker_write, NULL);
    avr_register_io_write(avr, GPIOR1_ADDR, data_write, NULL);
    avr_register_io_read(avr, GPIOR2_ADDR, data_read, NULL);
  } else {
    uint32_t flags = 0;
    avr_ioctl(avr, AVR_IOCTL_UART_GET_FLAGS('0'), &flags);
    flags &= ~AVR_UART_FLAG_STDIO;
    avr_ioctl(avr, AVR_IOCTL_UART_SET_FLAGS('0'), &flags);
    avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUTPUT), uart_out, NULL);
    avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUT_XON), uart_xon, NULL);
    avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUT_XOFF), uart_xoff, NULL);
    if (ticks || lockstep) avr_register_io_write(avr, GPIOR0_ADDR, tick_write, NULL);
    if (lockstep) avr->sleep = no_throttle;
    for (i = 0; i < n_adc; ++i)
      avr_raise_irq(avr_io_getirq(avr, AVR_IOCTL_ADC_GETIRQ, ADC_IRQ_ADC0 + adc_ch[i]), adc_in(adc_mv[i], vcc_mv));
  }
  int state = cpu_Running;
  if (lockstep) {
    if (!uart || rx_path) { fprintf(stderr, "--lockstep needs --uart and takes its bytes on stdin, not --rx\n"); return 2; }
    char *line = NULL;
    size_t lcap = 0;
    ssize_t got;
    printf("ready\n");
    fflush(stdout);
    while ((got = getline(&line, &lcap, stdin)) > 0) {
      if (!strncmp(line, "quit", 4)) break;
      unsigned long long until;
      double mv[4];
      int off = 0;
      if (sscanf(line, "step %llu %lf %lf %lf %lf %n", &until, &mv[0], &mv[1], &mv[2], &mv[3], &off) != 5) {
        fprintf(stderr, "bad lock-step request: %s", line); return 2;
      }
      for (i = 0; i < 4; ++i) avr_raise_irq(avr_io_getirq(avr, AVR_IOCTL_ADC_GETIRQ, ADC_IRQ_ADC0 + i), adc_in(mv[i], vcc_mv));
      const char *hex = line + off;
      size_t len = strcspn(hex, "\r\n");
      if (!(len == 1 && hex[0] == '-')) {  /* the bytes, one burst due now, after those still queued */
        static size_t bcap, acap;
        size_t nb = rx_n ? rx_end[rx_n - 1] : 0;
        if (len == 0 || len % 2) { fprintf(stderr, "bad lock-step bytes: %s", line); return 2; }
        if (rx_n + 1 > acap) {
          acap = acap ? 2 * acap : 256;
          rx_at = realloc(rx_at, acap * sizeof *rx_at);
          rx_end = realloc(rx_end, acap * sizeof *rx_end);
        }
        while (nb + len / 2 > bcap) rx_bytes = realloc(rx_bytes, bcap = bcap ? 2 * bcap : 4096);
        for (size_t k = 0; k < len; k += 2) {
          unsigned b;
          if (sscanf(hex + k, "%2x", &b) != 1) { fprintf(stderr, "bad lock-step bytes: %s", line); return 2; }
          rx_bytes[nb++] = (unsigned char)b;
        }
        rx_at[rx_n] = avr->cycle;
        rx_end[rx_n++] = nb;
      }
      while (state != cpu_Done && state != cpu_Crashed && avr->cycle < until) {
        state = avr_run(avr);
        while (rx_k < rx_n && rx_xon && avr->cycle >= rx_at[rx_k]) {
          avr_raise_irq(avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_INPUT), rx_bytes[rx_pos++]);
          if (rx_pos >= rx_end[rx_k]) rx_k++;
        }
      }
      if (state == cpu_Crashed) { fprintf(stderr, "firmware crashed at cycle %llu\n", (unsigned long long)avr->cycle); return 3; }
      printf("out %llu", (unsigned long long)avr->cycle);
      for (i = 0; i < n_pwm; ++i) {
        const struct pwm_ch *c = &pwm[i];
        unsigned duty = (avr->data[c->tccr] >> c->com_bit) & 1 ? avr->data[c->ocr]
                                                                : ((avr->data[c->port] >> c->bit) & 1) * 255u;
        printf(" %u", duty);
      }
      for (i = 0; i < n_port; ++i) printf(" %u", (unsigned)avr->data[ports[i]]);
      printf(" ");
      if (!tx_len) printf("-");
      for (size_t k = 0; k < tx_len; ++k) printf("%02x", tx_buf[k]);
      printf(" %zu", tk_len / 3);
      for (size_t k = 0; k < tk_len; ++k) printf(" %llu", tk_buf[k]);
      printf("\n");
      fflush(stdout);
      tx_len = tk_len = 0;
    }
    free(line);
    return eeprom_save(avr);
  }
  while (state != cpu_Done && state != cpu_Crashed) {
    state = avr_run(avr);
    /* UART0's receiver: the next burst's bytes once its cycle has come, while the FIFO takes them */
    while (rx_k < rx_n && rx_xon && avr->cycle >= rx_at[rx_k]) {
      avr_raise_irq(avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_INPUT), rx_bytes[rx_pos++]);
      if (rx_pos >= rx_end[rx_k]) rx_k++;
    }
    if (in_call) {
      unsigned sp = sp_get(avr);
      if (sp < sp_min) sp_min = sp;
    }
    if (max_cycles && avr->cycle >= max_cycles) break;
  }
  if (pending_line) printf("\n");
  fflush(stdout);
  if (ticks) fclose(ticks);
  if (rx_k < rx_n) fprintf(stderr, "rx: %zu of %zu bursts sent when the run ended\n", rx_k, rx_n);
  if (state == cpu_Crashed) { fprintf(stderr, "firmware crashed at cycle %llu\n", (unsigned long long)avr->cycle); return 3; }
  return eeprom_save(avr);
}
