/* Start and stop callgrind's instrumentation from Python (ctypes), and dump its counts, so
 * that the kernel calls are counted and not the interpreter's start, numba's import or the
 * cache's load (benchmarks/stiff_instructions.py). Outside valgrind they do nothing. */
#include <valgrind/callgrind.h>

void cg_start(void) { CALLGRIND_START_INSTRUMENTATION; }
void cg_stop(void) { CALLGRIND_STOP_INSTRUMENTATION; }
void cg_dump(void) { CALLGRIND_DUMP_STATS; }   /* writes a file and zeroes the counts */
