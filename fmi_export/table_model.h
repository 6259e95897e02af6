/*
 * servo-fmu's FMI layer: what it and a native model (models/<model>.c) agree on. The layer's back
 * end of every native model (table_model.c) runs the model from the tables the build generates into
 * model_info.h out of the model's Var table and State declarations (models/<model>.py):
 *
 *   - ModelVariables: every variable's value, by name (m->v.m1, m->v.x1), where the layer reads and
 *     writes what a host gets and sets, starting from the start values;
 *   - ModelState: the internal state a step advances and a saved state keeps (m->s.x, an array of
 *     a parameter's length allocated by the layer, an index into one).
 *
 * A native model writes its physics and nothing else:
 *
 *   model_derive   from the parameters in m->v: what the physics needs (matrices, a design) in
 *                  memory from model_memory, and the internal state m->s at its start. Called on
 *                  entering initialisation, whenever a parameter is set during it, and on every
 *                  restore of a saved state, each time with the state's arrays allocated and zero.
 *   model_step     advance m->s from time over h (s): a communication step, h > 0.
 *   model_outputs  the outputs in m->v at time (s) from the inputs, m->s and what model_derive
 *                  kept; called before an output is read after anything changed, and after every
 *                  derive, step and restore.
 *
 * Each returns 1, or 0 having logged why with layer_log (the layer names the FMI call). Tunable
 * parameters set after initialisation are not derived again: a model reads them from m->v.
 */
#ifndef SERVO_TABLE_MODEL_H
#define SERVO_TABLE_MODEL_H

#include <stddef.h>

#include "fmu_layer.h"

/* Where the value of MODEL_VARIABLES[i] lives in ModelVariables (a double for a Real, an int for
 * an Integer or a Boolean), and its start value. */
typedef struct {
    size_t offset;
    double start;
} VariableSlot;

/* A part of ModelState: doubles (a scalar, an array of a fixed length, or a pointer to an array
 * whose length is the value of the Integer variable MODEL_VARIABLES[sized_by]), or an int index
 * into the part MODEL_STATE[index_of]. */
typedef struct {
    const char *name;
    size_t offset;
    int is_index;
    int index_of; /* -1 unless is_index */
    size_t length; /* 0 when sized_by names the variable */
    int sized_by; /* -1 for a fixed length */
} StateSlot;

typedef enum { PHASE_INSTANTIATED, PHASE_INITIALISING, PHASE_RUNNING } ModelPhase;

typedef struct Model {
    ModelVariables v;
    ModelState s;
    void *derived;            /* what model_derive keeps, in memory from model_memory */
    const Instance *instance; /* to log through */
    double start_time;        /* s, of the experiment */
    double time;              /* s, of the outputs in v */
    /* the layer's own */
    ModelPhase phase;
    int derived_current, outputs_current;
    void **memory;
    size_t memory_count, memory_capacity;
} Model;

int model_derive(Model *m);
int model_step(Model *m, double time, double h);
int model_outputs(Model *m, double time);

/* bytes of zeroed memory for what model_derive computes, kept until the next derive or the end of
 * the model; NULL (logged) when there is none. */
void *model_memory(Model *m, size_t bytes);

#endif
