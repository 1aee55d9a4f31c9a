/* The machine's own floor for a 1 kHz timerfd tick, in C: what the Python scheduler could at best achieve.
 *
 * usage: timerfd_floor SECONDS [FIFO_PRIORITY (0 = none)] [PERIOD_US]
 * Prints one JSON object: lateness p50/p99/max (us) of each wake-up versus the deadline it waited for, missed
 * deadlines (expirations > 1, or a wake-up a whole period late), CPU use, the real-time settings granted, and the
 * sparse 1 us latency histogram.
 * Built by tools/bench/scheduler.py with `cc -O2` when cyclictest is not installed (and beside it when it is).
 */
#define _GNU_SOURCE
#include <errno.h>
#include <fcntl.h>
#include <sched.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/mman.h>
#include <sys/resource.h>
#include <sys/timerfd.h>
#include <time.h>
#include <unistd.h>

#define NBINS 200000 /* 1 us bins up to 200 ms; later wake-ups land in the last bin */
#define STALL_NS 20000000LL /* a wake-up gap this long is a whole-guest stall (reported apart) */

static int64_t now_ns(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (int64_t)ts.tv_sec * 1000000000LL + ts.tv_nsec;
}

static double cpu_s(void) {
    struct rusage ru;
    getrusage(RUSAGE_SELF, &ru);
    return ru.ru_utime.tv_sec + ru.ru_stime.tv_sec + (ru.ru_utime.tv_usec + ru.ru_stime.tv_usec) * 1e-6;
}

static long quantile_us(const uint64_t *bins, uint64_t n, double q) {
    uint64_t rank = (uint64_t)(q * (double)n), seen = 0;
    for (long i = 0; i < NBINS; i++) {
        seen += bins[i];
        if (seen > rank) return i;
    }
    return NBINS - 1;
}

int main(int argc, char **argv) {
    double seconds = argc > 1 ? atof(argv[1]) : 10.0;
    int prio = argc > 2 ? atoi(argv[2]) : 0;
    int64_t period = (argc > 3 ? atol(argv[3]) : 1000) * 1000LL;
    int fifo_ok = 0, mlock_ok = mlockall(MCL_CURRENT | MCL_FUTURE) == 0;
    int32_t zero = 0; /* like cyclictest: hold a 0 us PM QoS request while running (fd stays open) */
    int qos_fd = open("/dev/cpu_dma_latency", O_WRONLY | O_CLOEXEC);
    int qos_ok = qos_fd >= 0 && write(qos_fd, &zero, sizeof zero) == sizeof zero;
    if (prio > 0) {
        struct sched_param sp = {.sched_priority = prio};
        fifo_ok = sched_setscheduler(0, SCHED_FIFO, &sp) == 0;
    }
    static uint64_t bins[NBINS];
    int fd = timerfd_create(CLOCK_MONOTONIC, TFD_CLOEXEC);
    if (fd < 0) { perror("timerfd_create"); return 1; }
    int64_t first = now_ns() + 10 * period;
    struct itimerspec its = {
        .it_interval = {.tv_sec = period / 1000000000LL, .tv_nsec = period % 1000000000LL},
        .it_value = {.tv_sec = first / 1000000000LL, .tv_nsec = first % 1000000000LL},
    };
    if (timerfd_settime(fd, TFD_TIMER_ABSTIME, &its, NULL) != 0) { perror("timerfd_settime"); return 1; }
    int64_t total = (int64_t)(seconds * 1e9) / period, index = -1, missed = 0, stall_missed = 0, wakes = 0,
            max_ns = 0;
    double cpu0 = cpu_s();
    int64_t wall0 = now_ns();
    while (index + 1 < total) {
        uint64_t exp;
        if (read(fd, &exp, sizeof exp) != sizeof exp) { if (errno == EINTR) continue; perror("read"); return 1; }
        int64_t t = now_ns();
        /* lateness versus the deadline we were waiting for (the oldest expired one), as cyclictest measures */
        int64_t late = t - (first + (index + 1) * period);
        index += (int64_t)exp;
        int64_t miss = (int64_t)exp - 1 + (t - (first + index * period) >= period ? 1 : 0);
        missed += miss;
        if (late >= STALL_NS) stall_missed += miss;
        if (late < 0) late = 0;
        if (late > max_ns) max_ns = late;
        long bin = (long)(late / 1000);
        bins[bin < NBINS ? bin : NBINS - 1]++;
        wakes++;
    }
    double wall = (now_ns() - wall0) * 1e-9, cpu = cpu_s() - cpu0;
    printf("{\"tool\": \"timerfd_floor.c\", \"deadlines\": %lld, \"wakeups\": %lld, \"p50_us\": %ld, \"p99_us\": %ld, "
           "\"max_us\": %.1f, \"missed\": %lld, \"missed_pct\": %.4f, \"missed_in_stalls\": %lld, "
           "\"missed_excl_stalls_pct\": %.4f, \"cpu_s\": %.6f, \"wall_s\": %.6f, \"cpu_pct\": %.2f, \"fifo\": %s, "
           "\"mlock\": %s, \"cpu_dma_latency\": %s, \"hist\": {",
           (long long)total, (long long)wakes, quantile_us(bins, (uint64_t)wakes, 0.5),
           quantile_us(bins, (uint64_t)wakes, 0.99), max_ns / 1000.0, (long long)missed,
           100.0 * (double)missed / (double)total, (long long)stall_missed,
           100.0 * (double)(missed - stall_missed) / (double)total, cpu, wall, 100.0 * cpu / wall,
           fifo_ok ? "true" : "false", mlock_ok ? "true" : "false", qos_ok ? "true" : "false");
    const char *sep = ""; /* sparse latency histogram, 1 us bins, so the bench can merge rounds */
    for (long i = 0; i < NBINS; i++) {
        if (bins[i]) { printf("%s\"%ld\": %llu", sep, i, (unsigned long long)bins[i]); sep = ", "; }
    }
    printf("}}\n");
    return 0;
}
