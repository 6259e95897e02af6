/*
 * Test-only stand-in for the FMI layer's logging to a native model (fmu_layer.h): layer_log
 * collects the messages for the test to read. The rest of what the layer lends a back end is
 * fmi_export/layer_services.c; no FMI functions.
 */
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmu_layer.h"

static char messages[1 << 16];
static size_t length;

void layer_log(const Instance *instance, int status, const char *format, ...)
{
    va_list arguments;
    int written;
    (void)instance;
    if (length + 16 >= sizeof messages)
        return;
    length += (size_t)snprintf(messages + length, sizeof messages - length, "%d: ", status);
    va_start(arguments, format);
    written = vsnprintf(messages + length, sizeof messages - length, format, arguments);
    va_end(arguments);
    if (written > 0)
        length = length + (size_t)written < sizeof messages - 1 ? length + (size_t)written
                                                                 : sizeof messages - 2;
    messages[length++] = '\n';
    messages[length] = '\0';
}

/* The messages logged since the last call, and forget them. */
const char *stub_take_log(void)
{
    static char taken[sizeof messages];
    memcpy(taken, messages, length + 1);
    length = 0;
    messages[0] = '\0';
    return taken;
}

void stub_free_state(StateBuffer *buffer)
{
    free(buffer->data);
    buffer->data = NULL;
    buffer->size = buffer->capacity = 0;
}
