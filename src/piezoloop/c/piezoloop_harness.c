/* piezoloop_harness.c: what piezoloop.codegen.compile_c links beside an exported
 * controller to drive it from Python (ctypes): the struct's size, a loop over arrays of
 * (y, u_applied) and the same loop timed by the C clock. Not part of the export: a
 * target's own loop replaces it (docs/deploy.md). */
#define _POSIX_C_SOURCE 199309L
#include <stddef.h>
#include <time.h>

#include "piezoloop_controller.h"

size_t piezoloop_harness_sizeof(void) { return sizeof(piezoloop_controller); }

/* out[i] = step(c, y[i], u_applied[i]) for i < n */
void piezoloop_harness_steps(piezoloop_controller *c, long n, const piezoloop_real *y,
                             const piezoloop_real *u_applied, piezoloop_real *out)
{
    for (long i = 0; i < n; i++) out[i] = piezoloop_controller_step(c, y[i], u_applied[i]);
}

/* The same loop; returns its wall time, ns (CLOCK_MONOTONIC). */
double piezoloop_harness_time_ns(piezoloop_controller *c, long n, const piezoloop_real *y,
                                 const piezoloop_real *u_applied, piezoloop_real *out)
{
    struct timespec a, b;
    clock_gettime(CLOCK_MONOTONIC, &a);
    piezoloop_harness_steps(c, n, y, u_applied, out);
    clock_gettime(CLOCK_MONOTONIC, &b);
    return (double)(b.tv_sec - a.tv_sec) * 1e9 + (double)(b.tv_nsec - a.tv_nsec);
}

/* The same loop in blocks of `block` samples (the last one shorter), the wall time of
 * each into ns[] (ns; n / block rounded up of them). benchmarks/export_c.py keeps each
 * block's best over the repeats: a time slice another process takes on a loaded machine
 * then spoils one block of one repeat, not the whole run's figure; the work is the same
 * (every sample, in order). */
void piezoloop_harness_time_blocks(piezoloop_controller *c, long n, const piezoloop_real *y,
                                   const piezoloop_real *u_applied, piezoloop_real *out,
                                   long block, double *ns)
{
    for (long b = 0; b * block < n; b++) {
        long m = (n - b * block < block) ? n - b * block : block;
        ns[b] = piezoloop_harness_time_ns(c, m, y + b * block, u_applied + b * block,
                                          out + b * block);
    }
}
