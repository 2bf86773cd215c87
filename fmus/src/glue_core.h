/*
 * glue_core.h - FMI-version-independent core of the glue in fmus/src.
 *
 * fmi2_glue.c and fmi3_glue.c translate FMI calls into these functions; the
 * core owns the instance life cycle (state machine, time, variable access,
 * FMU state snapshots) on top of any ILC_MODEL (ilc_model.h). It knows
 * nothing of physics. No globals: every instance is independent.
 */
#ifndef GLUE_CORE_H
#define GLUE_CORE_H

#include <stddef.h>
#include "ilc_model.h"

/* Instance states, one bit each, so the mask table can OR them. */
typedef enum {
    GS_INSTANTIATED = 1 << 0,
    GS_INIT = 1 << 1,          /* initialization mode */
    GS_STEP = 1 << 2,          /* step mode (FMI 2: slave initialized) */
    GS_TERMINATED = 1 << 3,
    GS_ERROR = 1 << 4,
    GS_FATAL = 1 << 5
} glue_state;

#define GS_ANY (GS_INSTANTIATED | GS_INIT | GS_STEP | GS_TERMINATED | GS_ERROR)

/* FMI calls, for the mask table; see glue_core.c for the allowed states. */
typedef enum {
    GC_SET_DEBUG_LOGGING = 0,
    GC_SETUP_EXPERIMENT,
    GC_ENTER_INIT,
    GC_EXIT_INIT,
    GC_ENTER_STEP,
    GC_TERMINATE,
    GC_RESET,
    GC_GET_REAL,
    GC_SET_REAL,
    GC_GET_STATE,
    GC_SET_STATE,
    GC_FREE_STATE,
    GC_SERIALIZE,
    GC_DO_STEP,
    GC_GET_STATUS,
    GC_UNSUPPORTED,            /* calls this glue never supports */
    GC_N_CALLS
} glue_call;

/* Status values shared by both FMI versions (same numeric order as FMI). */
typedef enum { GST_OK = 0, GST_WARNING = 1, GST_DISCARD = 2, GST_ERROR = 3, GST_FATAL = 4 } glue_status;

/* Log categories declared in modelDescription.xml, in this order. */
typedef enum { GL_EVENTS = 0, GL_WARNING = 1, GL_ERROR = 2, GL_N_CATEGORIES = 3 } glue_category;
extern const char *const glue_category_names[GL_N_CATEGORIES];

struct glue_instance;
/* Version-specific sink for one formatted message. */
typedef void (*glue_log_sink)(struct glue_instance *inst, glue_status status,
                              const char *category, const char *message);

typedef struct glue_instance {
    const ilc_model *model;
    void *data;             /* current model data */
    void *start_data;       /* data as freshly instantiated, for reset */
    void *scratch;          /* initialization-mode preview of calculated values */
    char *name;
    double time;            /* s; the communication point the master passed, plus h */
    double start_time;      /* s */
    unsigned long long n_steps;
    glue_state state;
    int outputs_stale;      /* inputs changed since outputs() last ran */
    int scratch_valid;
    int logging_on;
    int category_on[GL_N_CATEGORIES];
    glue_log_sink sink;
    void *env;              /* version-specific callbacks */
    ilc_logger model_logger;
} glue_instance;

/* A saved FMU state: the glue's time/state plus a copy of the model data. */
typedef struct {
    double time;
    double start_time;
    unsigned long long n_steps;
    glue_state state;
    int outputs_stale;
    size_t data_size;
    /* model data follows */
} glue_snapshot_header;

glue_instance *glue_new(const char *name, int logging_on, glue_log_sink sink, void *env);
void glue_free(glue_instance *inst);
void glue_log(glue_instance *inst, glue_status status, const char *fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 3, 4)))
#endif
    ;
/* Returns nonzero (after logging) if `call` is illegal in the current state. */
int glue_not_allowed(glue_instance *inst, glue_call call, const char *fname);

glue_status glue_set_debug_logging(glue_instance *inst, int on, size_t n, const char *const cats[]);
glue_status glue_setup_experiment(glue_instance *inst, double start_time);
glue_status glue_enter_init(glue_instance *inst);
glue_status glue_exit_init(glue_instance *inst);
glue_status glue_do_step(glue_instance *inst, double t, double h);
glue_status glue_terminate(glue_instance *inst);
glue_status glue_reset(glue_instance *inst);
glue_status glue_get_real(glue_instance *inst, const unsigned int vr[], size_t n, double v[], int vr0_is_time);
glue_status glue_set_real(glue_instance *inst, const unsigned int vr[], size_t n, const double v[]);
glue_status glue_get_state(glue_instance *inst, void **state);
glue_status glue_set_state(glue_instance *inst, const void *state);
glue_status glue_free_state(glue_instance *inst, void **state);
size_t glue_state_size(const glue_instance *inst);
glue_status glue_serialize(glue_instance *inst, const void *state, unsigned char *buf, size_t size);
glue_status glue_deserialize(glue_instance *inst, const unsigned char *buf, size_t size, void **state);
/* Value references of the inputs with direct feedthrough to variable vr (its
 * `depends` list), written to out[0..max-1]; returns their count, or -1 (after
 * logging) for an unknown value reference or an unknown name in depends. */
long glue_dependencies(glue_instance *inst, unsigned int vr, unsigned int out[], size_t max);
/* Error for a call of a variable type or feature this glue does not provide. */
glue_status glue_unsupported(glue_instance *inst, const char *fname, size_t n);

#endif
