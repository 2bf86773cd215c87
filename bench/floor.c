/*
 * floor.c - the cost floor of the humanoid stepping case: N joint FMUs and N
 * valve-controller FMUs stepped at one rate, N command channels held from a
 * table, positions and commands recorded, with nothing but the FMI calls.
 *
 * It does by hand, in the same order, exactly the FMI calls that the
 * orchestrator's engine makes for the same schedule (see bench_stepping.py,
 * which writes the config and compares the recordings bit for bit):
 *
 *   every step n (t = n*h), k = n*unit_ticks base ticks:
 *     row = min(k / cmd_ticks, n_rows - 1)            command held (ZOH)
 *     joint j:       SetReal(joint_in  <- ctrl_out[j]);  GetReal(joint_out -> y[j])
 *     controller j:  SetReal(ref <- cmd[row][j], meas <- y[j]); GetReal(ctrl_out -> u[j])
 *     record y[j][0] (position) and cmd[row][j] (command) of every joint
 *     DoStep(t, h) every joint, then every controller
 *
 * Start values (parameters) are set after instantiation, before
 * initialization: the model's "start VR VALUE" lines for every instance,
 * then its "unit_start J VR VALUE" lines for instance J (the per-joint
 * parameters of plants/humanoid/joints.csv).
 *
 * Usage: floor CONFIG   (key value lines, written by bench_stepping.py)
 * Prints "stepping_s <wall s> cpu_s <process CPU s>" for the stepping loop
 * only (instantiation and initialization excluded, as in the orchestrator
 * measurement).
 */
#define _POSIX_C_SOURCE 200809L
#include <dlfcn.h>
#include <stdarg.h>
#include <stdbool.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "fmi2FunctionTypes.h"
#include "fmi3FunctionTypes.h"

#define MAXV 16

typedef struct {
    char lib[4096], token[512], resources[4096];
    unsigned in[MAXV], out[MAXV];
    int n_in, n_out;
    unsigned start_vr[256];
    double start_val[256];
    int n_start;
    unsigned *ustart_unit, *ustart_vr;   /* per-instance start values */
    double *ustart_val;
    int n_ustart, cap_ustart;
    unsigned *tmp_vr;                    /* start values of one instance */
    double *tmp_val;
    void *dll;
    void *set, *get, *step;
} model;

static int version, n_units;
static long n_steps, unit_ticks, cmd_ticks, n_rows;
static double h;
static model joint, ctrl;
static char cmd_file[4096], rec_file[4096];

static void die(const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    vfprintf(stderr, fmt, ap);
    va_end(ap);
    fputc('\n', stderr);
    exit(1);
}

static void log_fmi2(fmi2ComponentEnvironment env, fmi2String name, fmi2Status st, fmi2String cat,
                 fmi2String msg, ...)
{
    (void)env; (void)cat;
    if (st > fmi2Warning)
        fprintf(stderr, "[%s] %s\n", name, msg);
}

static void log_fmi3(fmi3InstanceEnvironment env, fmi3Status st, fmi3String cat, fmi3String msg)
{
    (void)env; (void)cat;
    if (st > fmi3Warning)
        fprintf(stderr, "[fmu] %s\n", msg);
}

static int read_list(char *s, unsigned *vrs, int max)
{
    int n = 0;
    for (char *tok = strtok(s, " \t\n"); tok && n < max; tok = strtok(NULL, " \t\n"))
        vrs[n++] = (unsigned)strtoul(tok, NULL, 10);
    return n;
}

static void read_config(const char *path)
{
    FILE *f = fopen(path, "r");
    if (!f)
        die("cannot open %s", path);
    char line[8192], key[64];
    while (fgets(line, sizeof line, f)) {
        int off = 0;
        if (sscanf(line, "%63s %n", key, &off) < 1 || key[0] == '#')
            continue;
        char *val = line + off;
        val[strcspn(val, "\n")] = 0;
        model *m = !strncmp(key, "joint_", 6) ? &joint : !strncmp(key, "ctrl_", 5) ? &ctrl : NULL;
        const char *k = m ? strchr(key, '_') + 1 : key;
        if (!strcmp(k, "fmi")) version = atoi(val);
        else if (!strcmp(k, "units")) n_units = atoi(val);
        else if (!strcmp(k, "steps")) n_steps = atol(val);
        else if (!strcmp(k, "h")) h = strtod(val, NULL);
        else if (!strcmp(k, "unit_ticks")) unit_ticks = atol(val);
        else if (!strcmp(k, "cmd_ticks")) cmd_ticks = atol(val);
        else if (!strcmp(k, "cmd_rows")) n_rows = atol(val);
        else if (!strcmp(k, "cmd_file")) snprintf(cmd_file, sizeof cmd_file, "%s", val);
        else if (!strcmp(k, "record_file")) snprintf(rec_file, sizeof rec_file, "%s", val);
        else if (m && !strcmp(k, "lib")) snprintf(m->lib, sizeof m->lib, "%s", val);
        else if (m && !strcmp(k, "token")) snprintf(m->token, sizeof m->token, "%s", val);
        else if (m && !strcmp(k, "resources")) snprintf(m->resources, sizeof m->resources, "%s", val);
        else if (m && !strcmp(k, "in")) m->n_in = read_list(val, m->in, MAXV);
        else if (m && !strcmp(k, "out")) m->n_out = read_list(val, m->out, MAXV);
        else if (m && !strcmp(k, "start")) {
            if (m->n_start >= 256 || sscanf(val, "%u %lf", &m->start_vr[m->n_start],
                                            &m->start_val[m->n_start]) != 2)
                die("bad start line: %s", line);
            m->n_start++;
        } else if (m && !strcmp(k, "unit_start")) {
            if (m->n_ustart == m->cap_ustart) {
                m->cap_ustart = m->cap_ustart ? 2 * m->cap_ustart : 256;
                m->ustart_unit = realloc(m->ustart_unit, sizeof(unsigned) * (size_t)m->cap_ustart);
                m->ustart_vr = realloc(m->ustart_vr, sizeof(unsigned) * (size_t)m->cap_ustart);
                m->ustart_val = realloc(m->ustart_val, sizeof(double) * (size_t)m->cap_ustart);
                if (!m->ustart_unit || !m->ustart_vr || !m->ustart_val)
                    die("out of memory");
            }
            if (sscanf(val, "%u %u %lf", &m->ustart_unit[m->n_ustart], &m->ustart_vr[m->n_ustart],
                       &m->ustart_val[m->n_ustart]) != 3)
                die("bad unit_start line: %s", line);
            m->n_ustart++;
        } else
            die("%s: unknown key '%s'", path, key);
    }
    fclose(f);
    /* joint: in = [valve command], out = [position, measurements...];
       controller: in = [reference, measurements...], out = [valve command] */
    if (joint.n_in != 1 || ctrl.n_out != 1 || ctrl.n_in != joint.n_out + 1 || joint.n_out < 1)
        die("config: need joint_in (1 vr), joint_out (>=1), ctrl_in (1 + len(joint_out)), "
            "ctrl_out (1)");
}

static void *sym(model *m, const char *name)
{
    void *p = dlsym(m->dll, name);
    if (!p)
        die("%s: no symbol %s", m->lib, name);
    return p;
}

static void load(model *m)
{
    m->dll = dlopen(m->lib, RTLD_NOW | RTLD_LOCAL);
    if (!m->dll)
        die("dlopen %s: %s", m->lib, dlerror());
    m->set = sym(m, version == 2 ? "fmi2SetReal" : "fmi3SetFloat64");
    m->get = sym(m, version == 2 ? "fmi2GetReal" : "fmi3GetFloat64");
    m->step = sym(m, version == 2 ? "fmi2DoStep" : "fmi3DoStep");
}

/* the start values of instance i: the model's, then the instance's own */
static int starts_of(model *m, int i)
{
    int n = 0;
    if (!m->tmp_vr) {
        m->tmp_vr = malloc(sizeof(unsigned) * (size_t)(m->n_start + m->n_ustart + 1));
        m->tmp_val = malloc(sizeof(double) * (size_t)(m->n_start + m->n_ustart + 1));
        if (!m->tmp_vr || !m->tmp_val)
            die("out of memory");
    }
    for (int k = 0; k < m->n_start; k++, n++) {
        m->tmp_vr[n] = m->start_vr[k];
        m->tmp_val[n] = m->start_val[k];
    }
    for (int k = 0; k < m->n_ustart; k++)
        if (m->ustart_unit[k] == (unsigned)i) {
            m->tmp_vr[n] = m->ustart_vr[k];
            m->tmp_val[n++] = m->ustart_val[k];
        }
    return n;
}

static fmi2CallbackFunctions cb2 = {log_fmi2, calloc, free, NULL, NULL};

static void *instantiate(model *m, int i, const char *kind)
{
    char name[64];
    snprintf(name, sizeof name, "%s%d", kind, i);
    if (version == 2) {
        fmi2Component c = ((fmi2InstantiateTYPE *)sym(m, "fmi2Instantiate"))(
            name, fmi2CoSimulation, m->token, m->resources, &cb2, fmi2False, fmi2False);
        if (!c)
            die("fmi2Instantiate %s failed", name);
        int ns = starts_of(m, i);
        if (ns && ((fmi2SetRealTYPE *)m->set)(c, m->tmp_vr, (size_t)ns, m->tmp_val) > fmi2Warning)
            die("%s: setting start values failed", name);
        if (((fmi2SetupExperimentTYPE *)sym(m, "fmi2SetupExperiment"))(c, fmi2False, 0, 0,
                                                                        fmi2False, 0) > fmi2Warning ||
            ((fmi2EnterInitializationModeTYPE *)sym(m, "fmi2EnterInitializationMode"))(c) > fmi2Warning ||
            ((fmi2ExitInitializationModeTYPE *)sym(m, "fmi2ExitInitializationMode"))(c) > fmi2Warning)
            die("%s: initialization failed", name);
        return c;
    }
    fmi3Instance c = ((fmi3InstantiateCoSimulationTYPE *)sym(m, "fmi3InstantiateCoSimulation"))(
        name, m->token, m->resources, fmi3False, fmi3False, fmi3False, fmi3False, NULL, 0, NULL,
        log_fmi3, NULL);
    if (!c)
        die("fmi3InstantiateCoSimulation %s failed", name);
    int ns = starts_of(m, i);
    if (ns && ((fmi3SetFloat64TYPE *)m->set)(c, m->tmp_vr, (size_t)ns, m->tmp_val, (size_t)ns)
              > fmi3Warning)
        die("%s: setting start values failed", name);
    if (((fmi3EnterInitializationModeTYPE *)sym(m, "fmi3EnterInitializationMode"))(
            c, fmi3False, 0, 0, fmi3False, 0) > fmi3Warning ||
        ((fmi3ExitInitializationModeTYPE *)sym(m, "fmi3ExitInitializationMode"))(c) > fmi3Warning)
        die("%s: initialization failed", name);
    return c;
}

static inline void set(model *m, void *c, const unsigned *vr, int n, const double *v)
{
    int st = version == 2 ? ((fmi2SetRealTYPE *)m->set)(c, vr, (size_t)n, v)
                          : ((fmi3SetFloat64TYPE *)m->set)(c, vr, (size_t)n, v, (size_t)n);
    if (st > 1)
        die("SetReal failed (%d)", st);
}

static inline void get(model *m, void *c, const unsigned *vr, int n, double *v)
{
    int st = version == 2 ? ((fmi2GetRealTYPE *)m->get)(c, vr, (size_t)n, v)
                          : ((fmi3GetFloat64TYPE *)m->get)(c, vr, (size_t)n, v, (size_t)n);
    if (st > 1)
        die("GetReal failed (%d)", st);
}

static inline void step(model *m, void *c, double t)
{
    int st;
    if (version == 2) {
        st = ((fmi2DoStepTYPE *)m->step)(c, t, h, fmi2True);
    } else {
        bool ev, term, early;
        double last;
        st = ((fmi3DoStepTYPE *)m->step)(c, t, h, fmi3True, &ev, &term, &early, &last);
        if (term || early)
            die("fmi3DoStep: terminate/early return at t=%g", t);
    }
    if (st > 1)
        die("DoStep failed at t=%g (%d)", t, st);
}

int main(int argc, char **argv)
{
    if (argc != 2)
        die("usage: %s CONFIG", argv[0]);
    read_config(argv[1]);
    load(&joint);
    load(&ctrl);
    int N = n_units, ny = joint.n_out;
    double *cmd = malloc(sizeof(double) * (size_t)(n_rows * N));
    FILE *f = fopen(cmd_file, "rb");
    if (!f || fread(cmd, sizeof(double), (size_t)(n_rows * N), f) != (size_t)(n_rows * N))
        die("cannot read %ld x %d doubles from %s", n_rows, N, cmd_file);
    fclose(f);
    void **jc = malloc(sizeof(void *) * (size_t)N), **cc = malloc(sizeof(void *) * (size_t)N);
    for (int j = 0; j < N; j++) {
        jc[j] = instantiate(&joint, j, "joint");
        cc[j] = instantiate(&ctrl, j, "ctrl");
    }
    double *y = calloc((size_t)(N * ny), sizeof(double));   /* joint outputs */
    double *u = calloc((size_t)N, sizeof(double));          /* controller outputs */
    double *in = malloc(sizeof(double) * (size_t)(ny + 1));
    double *rec = malloc(sizeof(double) * (size_t)(n_steps * 2 * N));
    if (!cmd || !y || !u || !in || !rec)
        die("out of memory");
    /* touch the recording before timing: the engine's buffer is preallocated too */
    memset(rec, 0, sizeof(double) * (size_t)(n_steps * 2 * N));

    struct timespec t0, t1, c0, c1;
    clock_gettime(CLOCK_MONOTONIC, &t0);
    clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &c0);
    for (long n = 0; n < n_steps; n++) {
        long row = n * unit_ticks / cmd_ticks;
        if (row >= n_rows)
            row = n_rows - 1;
        const double *c = cmd + row * N;
        double t = (double)n * h;
        for (int j = 0; j < N; j++) {
            set(&joint, jc[j], joint.in, 1, &u[j]);
            get(&joint, jc[j], joint.out, ny, &y[j * ny]);
        }
        for (int j = 0; j < N; j++) {
            in[0] = c[j];
            memcpy(in + 1, &y[j * ny], sizeof(double) * (size_t)ny);
            set(&ctrl, cc[j], ctrl.in, ny + 1, in);
            get(&ctrl, cc[j], ctrl.out, 1, &u[j]);
        }
        double *r = rec + n * 2 * N;
        for (int j = 0; j < N; j++) {
            r[j] = y[j * ny];
            r[N + j] = c[j];
        }
        for (int j = 0; j < N; j++)
            step(&joint, jc[j], t);
        for (int j = 0; j < N; j++)
            step(&ctrl, cc[j], t);
    }
    clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &c1);
    clock_gettime(CLOCK_MONOTONIC, &t1);
    printf("stepping_s %.6f cpu_s %.6f\n",
           (double)(t1.tv_sec - t0.tv_sec) + 1e-9 * (double)(t1.tv_nsec - t0.tv_nsec),
           (double)(c1.tv_sec - c0.tv_sec) + 1e-9 * (double)(c1.tv_nsec - c0.tv_nsec));
    if (rec_file[0]) {
        f = fopen(rec_file, "wb");
        if (!f || fwrite(rec, sizeof(double), (size_t)(n_steps * 2 * N), f) != (size_t)(n_steps * 2 * N))
            die("cannot write %s", rec_file);
        fclose(f);
    }
    return 0;
}
