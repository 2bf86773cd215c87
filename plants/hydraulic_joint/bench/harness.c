/*
 * Bench/accuracy harness: drives model.c directly (no FMI) so the cost per
 * communication step is the integrator's alone. Built and loaded through
 * ctypes by substep_bench.py; not part of the FMU.
 */
#define _POSIX_C_SOURCE 199309L
#define HJ_COUNT_SUBSTEPS
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

#include "../model.c"

static void quiet(void *env, int level, const char *fmt, ...) {
    (void)env;
    (void)level;
    va_list ap;
    va_start(ap, fmt);
    vfprintf(stderr, fmt, ap);
    fputc('\n', stderr);
    va_end(ap);
}

/* Rodas3 substeps tried since the last call (rejected ones included). */
long hj_take_substeps(void) {
    long n = hj_substeps;
    hj_substeps = 0;
    return n;
}

/* Runs n communication steps of dt s with valve_cmd u[k]; writes theta_true,
 * p_a, p_b before each step into out[3*k..]; *cpu_s = process CPU time of the
 * stepping, s. Returns 0, or -1 initialize failed, k+1 step k failed. */
int hj_run(const char **names, const double *vals, int np, const double *u, int n, double dt,
           double *out, double *cpu_s) {
    HydraulicJoint m;
    ilc_logger log = {NULL, quiet};
    memset(&m, 0, sizeof m);
    for (size_t i = 0; i < ILC_MODEL.n_variables; i++) {
        const ilc_variable *v = &ILC_MODEL.variables[i];
        if (v->causality == ILC_PARAMETER || v->causality == ILC_INPUT)
            *(double *)((char *)&m + v->offset) = v->start;
    }
    for (int k = 0; k < np; k++) {
        size_t i;
        for (i = 0; i < ILC_MODEL.n_variables; i++)
            if (strcmp(ILC_MODEL.variables[i].name, names[k]) == 0) break;
        if (i == ILC_MODEL.n_variables) {
            fprintf(stderr, "unknown variable %s\n", names[k]);
            return -1;
        }
        *(double *)((char *)&m + ILC_MODEL.variables[i].offset) = vals[k];
    }
    if (ILC_MODEL.initialize(&m, &log)) return -1;
    struct timespec a, b;
    clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &a);
    for (int k = 0; k < n; k++) {
        out[3 * k] = m.x[TH];
        out[3 * k + 1] = m.x[PA];
        out[3 * k + 2] = m.x[PB];
        m.valve_cmd = u[k];
        if (ILC_MODEL.step(&m, k * dt, dt, &log)) return k + 1;
    }
    clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &b);
    *cpu_s = (double)(b.tv_sec - a.tv_sec) + 1e-9 * (double)(b.tv_nsec - a.tv_nsec);
    return 0;
}
