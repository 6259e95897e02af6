/*
 * servo-fmu's FMI layer: what the layer and a model back end agree on.
 *
 * One layer serves every FMU of the package, whichever flavour runs its model and whichever FMI
 * version the host speaks: its core (layer_core.c) under an FMI 2.0 front (fmi2_layer.c) or an FMI
 * 3.0 one (fmi3_layer.c, native models only), over one back end:
 *   - the Python back end (python_model.c) runs a pythonfmu model in the host's interpreter;
 *   - the native back end (table_model.c) runs a model's C twin (models/<model>.c) over the tables
 *     generated from its Var table, no Python at run time;
 *   - the loop back end (models/closed_loop.c) runs a paper's closed loop of native models.
 *
 * The layer owns everything a host hands an FMU: the FMI state machine, the GUID, fmuType and
 * resource location checks, value references, types, causality and variability rules, ranges,
 * step sizes and communication points, finite outputs after a step, and the saved-state format
 * (a header naming the FMU, then the back end's payload). A back end is called only with calls
 * the standard allows in the current state and with value references of the right type, so it
 * carries none of those checks itself.
 *
 * The variable table comes from the FMU's modelDescription.xml, written at build time into
 * model_info.h (fmi_export.variable_table_header), which the Python model's Var table wrote: both
 * flavours of a model are built from the same modelDescription, so they share value references,
 * ranges and units by construction.
 */
#ifndef SERVO_FMU_LAYER_H
#define SERVO_FMU_LAYER_H

#include <stddef.h>

typedef enum { VAR_REAL, VAR_INTEGER, VAR_BOOLEAN, VAR_STRING } VariableType;
typedef enum { CAUSALITY_PARAMETER, CAUSALITY_INPUT, CAUSALITY_OUTPUT, CAUSALITY_LOCAL,
               CAUSALITY_CALCULATED_PARAMETER, CAUSALITY_INDEPENDENT } VariableCausality;
typedef enum { VARIABILITY_CONSTANT, VARIABILITY_FIXED, VARIABILITY_TUNABLE, VARIABILITY_DISCRETE,
               VARIABILITY_CONTINUOUS } VariableVariability;

typedef struct {
    unsigned int vr;
    const char *name;
    VariableType type;
    VariableCausality causality;
    VariableVariability variability;
    int has_min, exclusive_min; /* exclusive bounds: from the variable's servo-fmu annotation */
    double min;
    int has_max, exclusive_max;
    double max;
    const char *unit;           /* "" when none */
} Variable;

/* model_info.h defines MODEL_IDENTIFIER, MODEL_GUID, MODEL_VARIABLES[] and MODEL_N_VARIABLES. */

/* The instance of the layer a back end reports to. */
typedef struct Instance Instance;

/* Log through the host's logger: status is an fmi2Status or fmi3Status (0 OK, 1 warning, 2 discard,
 * 3 error, 4 fatal); OK messages (FMI 3.0: all messages) reach the host only when debug logging is on
 * for their category. printf-style. */
#if defined(__MINGW32__) /* C99 formats, as __USE_MINGW_ANSI_STDIO gives them */
#define LAYER_PRINTF(format_index, first_argument) __attribute__((format(gnu_printf, format_index, first_argument)))
#elif defined(__GNUC__)
#define LAYER_PRINTF(format_index, first_argument) __attribute__((format(printf, format_index, first_argument)))
#else
#define LAYER_PRINTF(format_index, first_argument)
#endif
void layer_log(const Instance *instance, int status, const char *format, ...) LAYER_PRINTF(3, 4);

/* 1 when x lies in v's declared range (each bound inclusive or exclusive as declared), else 0. */
int layer_in_range(const Variable *v, double x);

/* v's allowed range as text for a message: "(0, inf] kg", "any finite number (m)". */
void layer_range_text(const Variable *v, char *text, size_t size);

/* The instance's name, as the host gave it. */
const char *layer_instance_name(const Instance *instance);

/* A growing byte buffer a back end writes its saved state into. */
typedef struct {
    unsigned char *data;
    size_t size, capacity;
} StateBuffer;

/* Appends size bytes; returns 0 (and the buffer is unchanged) when memory runs out. */
int state_append(StateBuffer *buffer, const void *bytes, size_t size);

/* Appends 8 bytes, little-endian whatever the platform (a double as its IEEE 754 bits); 0 when
 * memory runs out. */
int state_put_u64(StateBuffer *buffer, unsigned long long value);
int state_put_double(StateBuffer *buffer, double value);

/* Reads a payload back in the order it was written; a read past its end gives 0 and sets ended. */
typedef struct {
    const unsigned char *data;
    size_t size, position;
    int ended;
} StateReader;

unsigned long long state_read_u64(StateReader *reader);
double state_read_double(StateReader *reader);

/*
 * The back end. Every function returns 1 on success, 0 on an error and -1 when the instance
 * cannot go on at all (fmi2Fatal), having logged why with layer_log (the layer names the FMI
 * function). ``model`` is the pointer model_instantiate returned.
 *
 *   model_instantiate    make a model with every variable at its start value. resources: the
 *                        local path of the unpacked resources folder ("" when the host gave none
 *                        and MODEL_NEEDS_RESOURCES is 0).
 *   model_free           release it; never fails.
 *   model_setup_experiment
 *                        the experiment starts at start_time (s); called before initialisation or
 *                        not at all (then it starts at 0).
 *   model_enter_initialization / model_exit_initialization
 *                        the FMI calls of those names: derive what the parameters imply (matrices,
 *                        delay lines); outputs must be readable from entering initialisation on.
 *   model_get / model_set
 *                        nvr values of one type by value reference (each of that type, checked by
 *                        the layer; set values are inside their declared range): values is a
 *                        double[] for Reals, an int[] for Integers and Booleans, a const char *[]
 *                        for Strings (which stay valid until the next call on the model). Setting
 *                        a parameter in initialisation mode re-derives what depends on it.
 *   model_do_step        advance from time to time + h (h > 0, finite; time is the model's own).
 *   model_save_state     append the model's whole state (every number that a restored model needs
 *                        to continue exactly as this one would) to buffer.
 *   model_load_state     restore a state model_save_state of this same model wrote, at the time
 *                        (s) the layer saved with it: afterwards every variable reads as it read
 *                        in the saved model; refuse (log, return 0, leave the model as it was) a
 *                        payload of the wrong size or with values no model of these parameters
 *                        can have.
 */
int model_instantiate(Instance *instance, const char *resources, void **model);
void model_free(void *model);
int model_setup_experiment(void *model, double start_time);
int model_enter_initialization(void *model);
int model_exit_initialization(void *model);
int model_get(void *model, VariableType type, const unsigned int vr[], size_t nvr, void *values);
int model_set(void *model, VariableType type, const unsigned int vr[], size_t nvr, const void *values);
int model_do_step(void *model, double time, double h);
int model_save_state(void *model, StateBuffer *buffer);
int model_load_state(void *model, const unsigned char *data, size_t size, double time);

#endif
