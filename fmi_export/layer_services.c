/*
 * servo-fmu's FMI layer: what it lends the back ends (fmu_layer.h) besides logging: saved-state
 * coding, little-endian whatever the platform, and the declared ranges of variables.
 */
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmu_layer.h"

int state_append(StateBuffer *buffer, const void *bytes, size_t size)
{
    if (size > SIZE_MAX - buffer->size) return 0;
    if (buffer->size + size > buffer->capacity) {
        size_t capacity = buffer->capacity ? buffer->capacity : 256;
        while (capacity < buffer->size + size) capacity = capacity > SIZE_MAX / 2 ? buffer->size + size : 2 * capacity;
        unsigned char *data = realloc(buffer->data, capacity);
        if (data == NULL) return 0;
        buffer->data = data;
        buffer->capacity = capacity;
    }
    if (size > 0) memcpy(buffer->data + buffer->size, bytes, size);
    buffer->size += size;
    return 1;
}

int state_put_u64(StateBuffer *buffer, unsigned long long value)
{
    unsigned char bytes[8];
    for (int i = 0; i < 8; i++) bytes[i] = (unsigned char)(value >> (8 * i));
    return state_append(buffer, bytes, 8);
}

int state_put_double(StateBuffer *buffer, double value)
{
    uint64_t bits;
    memcpy(&bits, &value, sizeof bits);
    return state_put_u64(buffer, bits);
}

unsigned long long state_read_u64(StateReader *reader)
{
    if (reader->ended || reader->size - reader->position < 8) {
        reader->ended = 1;
        return 0;
    }
    reader->position += 8;
    uint64_t value = 0;
    for (int i = 7; i >= 0; i--) value = value << 8 | reader->data[reader->position - 8 + (size_t)i];
    return value;
}

double state_read_double(StateReader *reader)
{
    uint64_t bits = state_read_u64(reader);
    double value;
    memcpy(&value, &bits, sizeof value);
    return value;
}

void layer_range_text(const Variable *v, char *text, size_t size)
{
    if (!v->has_min && !v->has_max) {
        snprintf(text, size, "any finite number%s%s%s", v->unit[0] ? " (" : "", v->unit, v->unit[0] ? ")" : "");
        return;
    }
    char low[32] = "-inf", high[32] = "inf";
    if (v->has_min) snprintf(low, sizeof low, "%g", v->min);
    if (v->has_max) snprintf(high, sizeof high, "%g", v->max);
    snprintf(text, size, "%c%s, %s%c%s%s", v->exclusive_min ? '(' : '[', low, high, v->exclusive_max ? ')' : ']',
             v->unit[0] ? " " : "", v->unit);
}

int layer_in_range(const Variable *v, double x)
{
    if (v->has_min && (v->exclusive_min ? x <= v->min : x < v->min)) return 0;
    if (v->has_max && (v->exclusive_max ? x >= v->max : x > v->max)) return 0;
    return 1;
}

