/*
 * servo-fmu's FMI 2.0 Co-Simulation front: every fmi2* function of an FMU, over the shared layer
 * (layer_core.c) and one model back end (fmu_layer.h). It fixes what is FMI 2.0's own:
 *
 *   - the state machine of FMI 2.0 section 4.2.4: a function called outside the states the standard
 *     allows returns fmi2Error, naming the function and the state; any fmi2Error puts the instance
 *     into the error state, any fmi2Fatal into the fatal state, where only fmi2FreeInstance is left;
 *   - fmi2Instantiate checks the GUID, the fmuType and (for a back end that loads files) that the
 *     resource location is a readable local folder, and returns NULL with one logged error;
 *   - the logger's message is a printf format, and warnings and errors reach the host whatever its
 *     debug logging settings.
 */
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "layer_core.h"
#include "model_info.h"

/* Which states each group of functions is allowed in (FMI 2.0, table of section 4.2.4). */
#define ANY_LIVE (STATE_INSTANTIATED | STATE_INITIALIZATION_MODE | STATE_STEP_COMPLETE | STATE_STEP_FAILED \
                  | STATE_TERMINATED | STATE_ERROR)
#define GETTABLE (STATE_INITIALIZATION_MODE | STATE_STEP_COMPLETE | STATE_STEP_FAILED | STATE_TERMINATED \
                  | STATE_ERROR)
#define SETTABLE (STATE_INSTANTIATED | STATE_INITIALIZATION_MODE | STATE_STEP_COMPLETE)
#define STATUS_STATES (STATE_STEP_COMPLETE | STATE_STEP_FAILED | STATE_TERMINATED)

#define REQUIRE(inst, function, states)                                  \
    do {                                                                 \
        if ((inst) == NULL) return fmi2Error;                            \
        if (!layer_allowed((inst), (function), (states))) return fmi2Error; \
    } while (0)

/* The logger's message is a printf format: the text goes in with '%' doubled and no arguments, which
 * reads right both in hosts that format it (fmpy, most tools) and in hosts that print it as is
 * (apart from the doubled '%'). */
static void emit(const Instance *inst, int status, const char *category, const char *text)
{
    size_t length = strlen(text), percents = 0;
    for (size_t i = 0; i < length; i++) percents += text[i] == '%';
    char *format = malloc(length + percents + 1);
    if (format == NULL) return;
    char *out = format;
    for (size_t i = 0; i < length; i++) {
        *out++ = text[i];
        if (text[i] == '%') *out++ = '%';
    }
    *out = '\0';
    ((fmi2CallbackLogger)inst->logger)(inst->environment, inst->name, (fmi2Status)status, category, format);
    free(format);
}

static const Flavour FMI2 = {
    {"instantiated", "initializationMode", "stepComplete", "stepFailed", "terminated", "error", "fatal"},
    {"Real", "Integer", "Boolean", "String"},
    "fmi2FreeInstance",
    "fmi2ExitInitializationMode",
    STATE_ERROR,
    ANY_LIVE,
    0,
    0, /* FMI 2.0 asks for it as well, but these FMUs never refused such steps: kept as released */
    emit,
};

/* ------------------------------------------------------------------------ */
/* Instances                                                                */
/* ------------------------------------------------------------------------ */

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }

const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn)
{
    (void)visible;
    Instance *inst = layer_new_instance(&FMI2, instanceName, functions ? (void (*)(void))functions->logger : NULL,
                                        functions ? functions->componentEnvironment : NULL, loggingOn);
    if (inst == NULL) return NULL;
    char problem[1024];
    if (fmuType != fmi2CoSimulation) {
        layer_log(inst, fmi2Error, "fmi2Instantiate: fmuType %d is not fmi2CoSimulation; %s is a co-simulation FMU only",
                  (int)fmuType, MODEL_IDENTIFIER);
    } else if (fmuGUID == NULL || strcmp(fmuGUID, MODEL_GUID) != 0) {
        layer_log(inst, fmi2Error, "fmi2Instantiate: GUID '%s' is not this FMU's '%s': the modelDescription.xml the "
                  "host read belongs to another build", fmuGUID ? fmuGUID : "(null)", MODEL_GUID);
    } else if ((inst->resources = layer_resources_from_uri(fmuResourceLocation, problem, sizeof problem)) == NULL) {
        layer_log(inst, fmi2Error, "fmi2Instantiate: %s", problem);
    } else if (model_instantiate(inst, inst->resources, &inst->model) > 0) {
        return inst;
    }
    layer_free_instance(inst);
    return NULL;
}

void fmi2FreeInstance(fmi2Component c) { layer_free_instance(c); }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[])
{
    Instance *inst = c;
    REQUIRE(inst, "fmi2SetDebugLogging", ANY_LIVE);
    if (nCategories > 0 && categories == NULL)
        return (fmi2Status)layer_fail(inst, fmi2Error, "fmi2SetDebugLogging: NULL categories");
    /* The categories named replace those enabled before; none names them all. Names not of this FMU
     * enable nothing. */
    unsigned int enabled = nCategories == 0 ? ALL_CATEGORIES : 0;
    for (size_t i = 0; i < nCategories; i++) enabled |= categories[i] ? layer_category_bit(categories[i]) : 0;
    inst->enabled_categories = loggingOn ? enabled : 0;
    return fmi2OK;
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime)
{
    Instance *inst = c;
    (void)toleranceDefined;
    (void)tolerance;
    REQUIRE(inst, "fmi2SetupExperiment", STATE_INSTANTIATED);
    return (fmi2Status)layer_setup_experiment(inst, "fmi2SetupExperiment", startTime, stopTimeDefined, stopTime);
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c)
{
    Instance *inst = c;
    REQUIRE(inst, "fmi2EnterInitializationMode", STATE_INSTANTIATED);
    return (fmi2Status)layer_enter_initialization(inst);
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c)
{
    Instance *inst = c;
    REQUIRE(inst, "fmi2ExitInitializationMode", STATE_INITIALIZATION_MODE);
    return (fmi2Status)layer_exit_initialization(inst, "fmi2ExitInitializationMode");
}

fmi2Status fmi2Terminate(fmi2Component c)
{
    Instance *inst = c;
    REQUIRE(inst, "fmi2Terminate", STATE_STEP_COMPLETE | STATE_STEP_FAILED);
    inst->state = STATE_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c)
{
    Instance *inst = c;
    REQUIRE(inst, "fmi2Reset", ANY_LIVE);
    return (fmi2Status)layer_reset(inst, "fmi2Reset");
}

/* ------------------------------------------------------------------------ */
/* Getting and setting variables                                            */
/* ------------------------------------------------------------------------ */

#define GETTER(function, ctype, var_type)                                                          \
    fmi2Status function(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, ctype value[]) \
    {                                                                                              \
        Instance *inst = c;                                                                        \
        REQUIRE(inst, #function, GETTABLE);                                                        \
        return (fmi2Status)layer_get_values(inst, #function, var_type, vr, nvr, value);            \
    }

GETTER(fmi2GetReal, fmi2Real, VAR_REAL)
GETTER(fmi2GetInteger, fmi2Integer, VAR_INTEGER)
GETTER(fmi2GetBoolean, fmi2Boolean, VAR_BOOLEAN)
GETTER(fmi2GetString, fmi2String, VAR_STRING)

#define SETTER(function, ctype, var_type)                                                                \
    fmi2Status function(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const ctype value[]) \
    {                                                                                                    \
        Instance *inst = c;                                                                              \
        REQUIRE(inst, #function, SETTABLE);                                                              \
        return (fmi2Status)layer_set_values(inst, #function, var_type, vr, nvr, value);                  \
    }

SETTER(fmi2SetReal, fmi2Real, VAR_REAL)
SETTER(fmi2SetInteger, fmi2Integer, VAR_INTEGER)
SETTER(fmi2SetBoolean, fmi2Boolean, VAR_BOOLEAN)
SETTER(fmi2SetString, fmi2String, VAR_STRING)

/* ------------------------------------------------------------------------ */
/* FMU state                                                                */
/* ------------------------------------------------------------------------ */

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate)
{
    Instance *inst = c;
    REQUIRE(inst, "fmi2GetFMUstate", ANY_LIVE);
    return (fmi2Status)layer_get_fmu_state(inst, "fmi2GetFMUstate", FMUstate);
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate)
{
    Instance *inst = c;
    REQUIRE(inst, "fmi2SetFMUstate", ANY_LIVE);
    return (fmi2Status)layer_set_fmu_state(inst, "fmi2SetFMUstate", FMUstate);
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate)
{
    Instance *inst = c;
    REQUIRE(inst, "fmi2FreeFMUstate", ANY_LIVE);
    layer_free_fmu_state(FMUstate);
    return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size)
{
    Instance *inst = c;
    REQUIRE(inst, "fmi2SerializedFMUstateSize", ANY_LIVE);
    return (fmi2Status)layer_serialized_size(inst, "fmi2SerializedFMUstateSize", FMUstate, size);
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[], size_t size)
{
    Instance *inst = c;
    REQUIRE(inst, "fmi2SerializeFMUstate", ANY_LIVE);
    return (fmi2Status)layer_serialize(inst, "fmi2SerializeFMUstate", FMUstate, (unsigned char *)serializedState,
                                       size);
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *FMUstate)
{
    Instance *inst = c;
    REQUIRE(inst, "fmi2DeSerializeFMUstate", ANY_LIVE);
    return (fmi2Status)layer_deserialize(inst, "fmi2DeSerializeFMUstate", (const unsigned char *)serializedState,
                                         size, FMUstate);
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[], size_t nUnknown,
                                        const fmi2ValueReference vKnown_ref[], size_t nKnown,
                                        const fmi2Real dvKnown[], fmi2Real dvUnknown[])
{
    Instance *inst = c;
    (void)vUnknown_ref; (void)nUnknown; (void)vKnown_ref; (void)nKnown; (void)dvKnown; (void)dvUnknown;
    REQUIRE(inst, "fmi2GetDirectionalDerivative", GETTABLE);
    return (fmi2Status)layer_fail(
        inst, fmi2Error, "fmi2GetDirectionalDerivative is not supported (providesDirectionalDerivative is false)");
}

/* ------------------------------------------------------------------------ */
/* Co-simulation                                                            */
/* ------------------------------------------------------------------------ */

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[])
{
    Instance *inst = c;
    (void)vr; (void)nvr; (void)order; (void)value;
    REQUIRE(inst, "fmi2SetRealInputDerivatives", SETTABLE);
    return (fmi2Status)layer_fail(inst, fmi2Error,
                                  "fmi2SetRealInputDerivatives is not supported (canInterpolateInputs is false)");
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[])
{
    Instance *inst = c;
    (void)vr; (void)nvr; (void)order; (void)value;
    REQUIRE(inst, "fmi2GetRealOutputDerivatives", GETTABLE);
    return (fmi2Status)layer_fail(inst, fmi2Error,
                                  "fmi2GetRealOutputDerivatives is not supported (maxOutputDerivativeOrder is 0)");
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint)
{
    Instance *inst = c;
    (void)noSetFMUStatePriorToCurrentPoint;
    REQUIRE(inst, "fmi2DoStep", STATE_STEP_COMPLETE);
    return (fmi2Status)layer_do_step(inst, "fmi2DoStep", currentCommunicationPoint, communicationStepSize);
}

fmi2Status fmi2CancelStep(fmi2Component c)
{
    Instance *inst = c;
    if (inst == NULL) return fmi2Error;
    return (fmi2Status)layer_fail(inst, fmi2Error,
                                  "fmi2CancelStep is not allowed in state %s: fmi2DoStep never returns fmi2Pending",
                                  layer_state_name(inst));
}
fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value)
{
    Instance *inst = c;
    (void)s; (void)value;
    REQUIRE(inst, "fmi2GetStatus", STATUS_STATES);
    layer_log(inst, fmi2Discard, "fmi2GetStatus: no status is kept (fmi2DoStep never returns fmi2Pending)");
    return fmi2Discard;
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value)
{
    Instance *inst = c;
    REQUIRE(inst, "fmi2GetRealStatus", STATUS_STATES);
    if (s == fmi2LastSuccessfulTime && value != NULL) {
        *value = inst->time;
        return fmi2OK;
    }
    layer_log(inst, fmi2Discard, "fmi2GetRealStatus: only fmi2LastSuccessfulTime is available");
    return fmi2Discard;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value)
{
    Instance *inst = c;
    (void)s; (void)value;
    REQUIRE(inst, "fmi2GetIntegerStatus", STATUS_STATES);
    layer_log(inst, fmi2Discard, "fmi2GetIntegerStatus: no integer status exists");
    return fmi2Discard;
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value)
{
    Instance *inst = c;
    REQUIRE(inst, "fmi2GetBooleanStatus", STATUS_STATES);
    if (s == fmi2Terminated && value != NULL) {
        *value = fmi2False; /* the model never asks to end the simulation */
        return fmi2OK;
    }
    layer_log(inst, fmi2Discard, "fmi2GetBooleanStatus: only fmi2Terminated is available");
    return fmi2Discard;
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value)
{
    Instance *inst = c;
    (void)s; (void)value;
    REQUIRE(inst, "fmi2GetStringStatus", STATUS_STATES);
    layer_log(inst, fmi2Discard, "fmi2GetStringStatus: no string status exists");
    return fmi2Discard;
}
