/*
 * c_loop — the C reference for bench/loop_timing.py: a fixed-rate loop on absolute
 * CLOCK_MONOTONIC deadlines t_k = t_0 + k*T with clock_nanosleep(TIMER_ABSTIME), the
 * same grid and the same overrun rule (work ended after t_{k+1} -> skip to the first
 * future deadline) as daemon/loop/scheduler.py, with no work in the tick.
 *
 * usage: c_loop RATE_HZ DURATION_S PRIORITY CPU LOCK OUT
 *        c_loop probe DURATION_S PRIORITY CPU
 *   PRIORITY  SCHED_FIFO priority, 0 = stay SCHED_OTHER
 *   CPU       CPU to pin to, -1 = any
 *   LOCK      1 = mlockall(MCL_CURRENT | MCL_FUTURE)
 *   OUT       file for the wake latencies: one int64 (ns, native endian) per tick
 *
 * Prints one JSON object: ticks, overruns, skipped, drift_ns (last tick's wake time
 * minus its grid time) and what the real-time set-up got ("ok" or the errno text).
 *
 * probe: the machine's own noise floor. Spin reading the clock (100 ms slices with
 * 100 ms sleeps between, so RT throttling never cuts in) and count the gaps between
 * consecutive reads: a gap is time this CPU was taken from a FIFO task that never
 * sleeps — interrupts, or on a VM the host running something else on this vCPU. No
 * loop on this CPU can wake more punctually than these gaps allow.
 *
 * Built by the bench: cc -O2 -Wall -o bench/build/c_loop bench/c_loop.c
 */
#define _GNU_SOURCE
#include <errno.h>
#include <sched.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/mman.h>
#include <sys/prctl.h>
#include <time.h>

static int64_t now_ns(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (int64_t)ts.tv_sec * 1000000000LL + ts.tv_nsec;
}

static void sleep_until_ns(int64_t deadline_ns)
{
    struct timespec ts = {deadline_ns / 1000000000LL, deadline_ns % 1000000000LL};
    while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, NULL) == EINTR) {
    }
}

static const char *result(int rc)
{
    return rc == 0 ? "ok" : strerror(errno);
}

static int probe(double duration_s, int priority, int cpu)
{
    if (priority > 0) {
        struct sched_param sp = {.sched_priority = priority};
        sched_setscheduler(0, SCHED_FIFO, &sp);
    }
    if (cpu >= 0) {
        cpu_set_t set;
        CPU_ZERO(&set);
        CPU_SET(cpu, &set);
        sched_setaffinity(0, sizeof set, &set);
    }
    const int64_t slice_ns = 100000000LL;
    int64_t spun_ns = 0, lost_ns = 0, over10us = 0, over100us = 0, over1ms = 0, max_gap = 0;
    while (spun_ns < (int64_t)(duration_s * 1e9)) {
        int64_t start = now_ns(), prev = start, t = start;
        while (t - start < slice_ns) {
            t = now_ns();
            int64_t gap = t - prev;
            if (gap > 10000) {
                over10us++;
                lost_ns += gap;
                over100us += gap > 100000;
                over1ms += gap > 1000000;
            }
            if (gap > max_gap)
                max_gap = gap;
            prev = t;
        }
        spun_ns += t - start;
        sleep_until_ns(now_ns() + slice_ns);
    }
    printf("{\"spun_s\": %.3f, \"gaps_over_10us\": %lld, \"gaps_over_100us\": %lld, "
           "\"gaps_over_1ms\": %lld, \"max_gap_us\": %.1f, \"lost_percent\": %.3f}\n",
           spun_ns / 1e9, (long long)over10us, (long long)over100us, (long long)over1ms,
           max_gap / 1e3, 100.0 * lost_ns / spun_ns);
    return 0;
}

int main(int argc, char **argv)
{
    if (argc == 5 && strcmp(argv[1], "probe") == 0)
        return probe(atof(argv[2]), atoi(argv[3]), atoi(argv[4]));
    if (argc != 7) {
        fprintf(stderr, "usage: %s RATE_HZ DURATION_S PRIORITY CPU LOCK OUT\n"
                        "       %s probe DURATION_S PRIORITY CPU\n", argv[0], argv[0]);
        return 2;
    }
    double rate_hz = atof(argv[1]);
    double duration_s = atof(argv[2]);
    int priority = atoi(argv[3]);
    int cpu = atoi(argv[4]);
    int lock = atoi(argv[5]);
    const char *out_path = argv[6];
    if (rate_hz <= 0 || duration_s <= 0) {
        fprintf(stderr, "c_loop: RATE_HZ and DURATION_S must be > 0\n");
        return 2;
    }
    int64_t period_ns = (int64_t)(1e9 / rate_hz + 0.5);
    int64_t n = (int64_t)(duration_s * rate_hz + 0.5);
    int64_t *lat = calloc((size_t)n, sizeof *lat);
    if (!lat) {
        fprintf(stderr, "c_loop: out of memory\n");
        return 2;
    }

    /* the same set-up as daemon/loop/realtime.py, in the same order */
    const char *slack = result(prctl(PR_SET_TIMERSLACK, 1UL, 0, 0, 0));
    const char *fifo = "not requested", *affinity = "not requested", *mlock = "not requested";
    if (priority > 0) {
        struct sched_param sp = {.sched_priority = priority};
        fifo = result(sched_setscheduler(0, SCHED_FIFO, &sp));
    }
    if (cpu >= 0) {
        cpu_set_t set;
        CPU_ZERO(&set);
        CPU_SET(cpu, &set);
        affinity = result(sched_setaffinity(0, sizeof set, &set));
    }
    if (lock) {
        mlock = result(mlockall(MCL_CURRENT | MCL_FUTURE));
    }
    memset(lat, 0, (size_t)n * sizeof *lat); /* touch every page before the loop */

    int64_t t0 = now_ns() + period_ns;
    int64_t k = 0, ticks = 0, overruns = 0, skipped = 0, last_woke = 0, last_k = 0;
    while (ticks < n) {
        int64_t deadline = t0 + k * period_ns;
        sleep_until_ns(deadline);
        int64_t woke = now_ns();
        lat[ticks++] = woke - deadline;
        last_woke = woke;
        last_k = k;
        int64_t end = now_ns();
        if (end > t0 + (k + 1) * period_ns) { /* overrun: skip to the first future deadline */
            overruns++;
            int64_t next = (end - t0) / period_ns + 1;
            skipped += next - (k + 1);
            k = next;
        } else {
            k++;
        }
    }

    FILE *f = fopen(out_path, "wb");
    if (!f || fwrite(lat, sizeof *lat, (size_t)ticks, f) != (size_t)ticks) {
        fprintf(stderr, "c_loop: cannot write %s: %s\n", out_path, strerror(errno));
        return 1;
    }
    fclose(f);
    printf("{\"ticks\": %lld, \"overruns\": %lld, \"skipped\": %lld, \"drift_ns\": %lld, "
           "\"period_ns\": %lld, \"timer_slack\": \"%s\", \"sched_fifo\": \"%s\", "
           "\"affinity\": \"%s\", \"mlockall\": \"%s\"}\n",
           (long long)ticks, (long long)overruns, (long long)skipped,
           (long long)(last_woke - (t0 + last_k * period_ns)), (long long)period_ns, slack,
           fifo, affinity, mlock);
    free(lat);
    return 0;
}
