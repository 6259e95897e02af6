/*
 * servo-fmu's FMI layer, the part every FMI version shares (layer_core.c): the instance, its machine
 * states, logging, the variable table checks, the step and initialisation checks, the saved-state
 * format and the resource location. A front (fmi2_layer.c, fmi3_layer.c) defines the FMI functions
 * of one version of the standard over it: which states each function is allowed in, the names the
 * messages use, the host's logger and the argument types of its functions.
 *
 * Statuses are ints with the numbering fmi2Status and fmi3Status share (LAYER_OK ... LAYER_FATAL);
 * a front casts them to its own status type.
 */
#ifndef SERVO_FMU_LAYER_CORE_H
#define SERVO_FMU_LAYER_CORE_H

#include <stddef.h>

#include "fmu_layer.h"

enum { LAYER_OK = 0, LAYER_WARNING = 1, LAYER_DISCARD = 2, LAYER_ERROR = 3, LAYER_FATAL = 4 };

/* The union of the states of both versions' co-simulation state machines; a version uses some. The
 * numbers are part of the saved-state format. FMI 3.0's Step Mode is STATE_STEP_COMPLETE. */
typedef enum {
    STATE_INSTANTIATED = 1 << 0,
    STATE_INITIALIZATION_MODE = 1 << 1,
    STATE_STEP_COMPLETE = 1 << 2,
    STATE_STEP_FAILED = 1 << 3,
    STATE_TERMINATED = 1 << 4,
    STATE_ERROR = 1 << 5,
    STATE_FATAL = 1 << 6
} MachineState;

#define LAYER_N_STATES 7

/* The log categories every FMU of the package declares, as bits of Instance.enabled_categories. */
enum {
    CATEGORY_WARNING = 1 << 0,
    CATEGORY_DISCARD = 1 << 1,
    CATEGORY_ERROR = 1 << 2,
    CATEGORY_FATAL = 1 << 3,
    CATEGORY_ALL = 1 << 4,
    ALL_CATEGORIES = (1 << 5) - 1
};

/* What one version of the standard makes of the shared machinery. */
typedef struct {
    const char *state_names[LAYER_N_STATES]; /* by bit position; NULL for a state the version lacks */
    const char *type_names[4];               /* by VariableType */
    const char *free_instance;               /* the one function left after a fatal error */
    const char *exit_initialization;         /* the function after which fixed parameters are fixed */
    MachineState error_state;                /* where an error leaves the instance */
    unsigned int restorable_states;          /* states a saved state may hold */
    int filter_every_status;                 /* 1: debug logging settings silence errors too */
    int refuses_steps_past_stop_time;        /* 1: a step may not end after the stopTime announced */
    /* Hands one finished message to the host's logger. */
    void (*emit)(const Instance *inst, int status, const char *category, const char *text);
} Flavour;

typedef struct SavedState SavedState; /* an FMU state: the serialised form itself */

struct Instance {
    const Flavour *flavour;
    char *name;
    void (*logger)(void);      /* the host's logger, as a generic function pointer: emit casts it back */
    void *environment;
    unsigned int enabled_categories; /* CATEGORY_* bits */
    char *resources;           /* local path of the resources folder, "" when none */
    MachineState state;
    double time;               /* the FMU's time: the start time, then the end of the last step */
    int stop_time_defined;     /* the stop time the host announced, if any */
    double stop_time;
    void *model;               /* NULL only after a failed reset */
    SavedState *states;        /* the FMU states this instance made and the host still holds */
};

struct SavedState {
    unsigned char *bytes;
    size_t size;
    Instance *owner;           /* which frees it, if the host does not */
    SavedState *previous, *next;
};



/* Instances */
Instance *layer_new_instance(const Flavour *flavour, const char *name, void (*logger)(void), void *environment,
                             int logging_on);
void layer_free_instance(Instance *inst); /* the model too, if any */
/* The resources folder of a file URI (FMI 2.0 fmuResourceLocation) or of a local path (FMI 3.0
 * resourcePath, NULL when none): a copy, or NULL with why in problem. */
char *layer_resources_from_uri(const char *location, char *problem, size_t size);
char *layer_resources_from_path(const char *path, char *problem, size_t size);
int layer_reset(Instance *inst, const char *function);

/* Logging and the machine */
int layer_fail(Instance *inst, int status, const char *format, ...) LAYER_PRINTF(3, 4);
int layer_model_status(Instance *inst, int result);
int layer_allowed(Instance *inst, const char *function, unsigned int states);
const char *layer_state_name(const Instance *inst);
/* The category bit of a category name, 0 for none of the package's. */
unsigned int layer_category_bit(const char *category);

/* Initialisation and stepping */
int layer_setup_experiment(Instance *inst, const char *function, double start_time, int stop_time_defined,
                           double stop_time);
int layer_enter_initialization(Instance *inst);
int layer_exit_initialization(Instance *inst, const char *function);
int layer_do_step(Instance *inst, const char *function, double current_communication_point, double step_size);

/* Variables: checks by the table, then the back end. values are double, int or const char * arrays
 * by type (booleans as int). */
int layer_get_values(Instance *inst, const char *function, VariableType type, const unsigned int vr[], size_t nvr,
                     void *values);
int layer_set_values(Instance *inst, const char *function, VariableType type, const unsigned int vr[], size_t nvr,
                     const void *values);
/* 1 when every variable named has a start value a host may read before initialisation (inputs and
 * parameters; the rest is calculated), else an error naming the first that has none. */
int layer_check_start_values(Instance *inst, const char *function, const unsigned int vr[], size_t nvr);

/* FMU states */
int layer_get_fmu_state(Instance *inst, const char *function, void **fmu_state);
int layer_set_fmu_state(Instance *inst, const char *function, const void *fmu_state);
void layer_free_fmu_state(void **fmu_state);
int layer_serialized_size(Instance *inst, const char *function, const void *fmu_state, size_t *size);
int layer_serialize(Instance *inst, const char *function, const void *fmu_state, unsigned char bytes[], size_t size);
int layer_deserialize(Instance *inst, const char *function, const unsigned char bytes[], size_t size,
                      void **fmu_state);

#endif
