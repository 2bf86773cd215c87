/*
 * table_dump.c - prints ILC_MODEL's variable table as JSON on stdout.
 *
 * Compiled together with a model's sources by fmus/build.py so that the C
 * table stays the only source of truth for modelDescription.xml.
 */
#include <math.h>
#include <stdio.h>

#include "ilc_model.h"

static void put_string(const char *s)
{
    if (!s) {
        fputs("null", stdout);
        return;
    }
    putchar('"');
    for (; *s; s++) {
        unsigned char ch = (unsigned char)*s;
        if (ch == '"' || ch == '\\') printf("\\%c", ch);
        else if (ch < 0x20) printf("\\u%04x", ch);
        else putchar(ch);
    }
    putchar('"');
}

static void put_number(double x)
{
    if (isfinite(x)) printf("%.17g", x);
    else fputs("null", stdout);
}

int main(void)
{
    const ilc_model *m = &ILC_MODEL;
    size_t i;
    fputs("{\"name\": ", stdout);
    put_string(m->name);
    fputs(", \"description\": ", stdout);
    put_string(m->description);
    printf(", \"data_size\": %lu, \"n_variables\": %lu, \"default_step\": ", (unsigned long)m->data_size,
           (unsigned long)m->n_variables);
    put_number(m->default_step);
    printf(", \"has_functions\": %s", (m->initialize && m->outputs && m->step) ? "true" : "false");
    fputs(", \"variables\": [", stdout);
    for (i = 0; i < m->n_variables; i++) {
        const ilc_variable *v = &m->variables[i];
        fputs(i ? ",\n  {\"name\": " : "\n  {\"name\": ", stdout);
        put_string(v->name);
        printf(", \"causality\": %d, \"variability\": %d, \"unit\": ", (int)v->causality, (int)v->variability);
        put_string(v->unit);
        fputs(", \"start\": ", stdout);
        put_number(v->start);
        fputs(", \"description\": ", stdout);
        put_string(v->description);
        printf(", \"offset\": %lu, \"depends\": ", (unsigned long)v->offset);
        put_string(v->depends);
        putchar('}');
    }
    fputs("]}\n", stdout);
    return 0;
}
