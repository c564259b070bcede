"""Text of the files beside the generated C: header comment, example ``main.c``, build files."""

from __future__ import annotations

import casadi as ca

__all__ = ["header_comment", "main_c", "makefile", "readme"]

_CALLING = """\
 * Calling convention (CasADi's C API, the same for every function F below):
 *   casadi_int n_arg, n_res, n_iw, n_w;  F_work(&n_arg, &n_res, &n_iw, &n_w);
 *   const casadi_real* arg[n_arg];  casadi_real* res[n_res];  (extra entries = 0)
 *   casadi_int iw[n_iw];  casadi_real w[n_w];
 *   arg[i] = input i, res[j] = output j (dense columns of the sizes below, doubles);
 *   int mem = F_checkout();  int status = F(arg, res, iw, w, mem);  F_release(mem);
 *   status 0 means success. F_SZ_ARG, F_SZ_RES, F_SZ_IW, F_SZ_W give the sizes as macros.
 * No allocation, no global state besides CasADi's memory pool; needs only <math.h>.
 * Frames: NED inertial, FRD body, ZYX Euler angles; SI units, angles in rad;
 * rotors in the order of the vehicle file (rotor 1 first).
"""


def _port_lines(kind: str, index: int, port) -> list[str]:
    lines = [f" *   {kind}[{index}] {port.name}[{port.size}]: {port.meaning}"]
    for k, entry in enumerate(port.entries):
        lines.append(f" *       [{k}] {entry}")
    return lines


def header_comment(title: str, signatures) -> str:
    """The documentation comment put at the top of the generated header."""
    lines = [
        "/* rotoropt C export: " + title,
        f" * Generated with CasADi {ca.__version__} code generation; self-contained C99.",
        " *",
        *_CALLING.rstrip("\n").splitlines(),
    ]
    for signature in signatures:
        rate = f"; call at {signature.rate:g} Hz" if signature.rate else ""
        lines += [" *", f" * {signature}", f" *   {signature.summary}{rate}"]
        for k, port in enumerate(signature.inputs):
            lines += _port_lines("arg", k, port)
        for k, port in enumerate(signature.outputs):
            lines += _port_lines("res", k, port)
    lines.append(" */")
    return "\n".join(lines) + "\n"


def _array(name: str, values) -> str:
    numbers = [repr(float(v)) for v in values]
    rows = [", ".join(numbers[k : k + 4]) for k in range(0, len(numbers), 4)]
    body = ",\n    ".join(rows)
    return f"static const casadi_real {name}[{len(numbers)}] = {{\n    {body}}};"


def main_c(stem: str, title: str, signatures, examples, command: str) -> str:
    """An example program that evaluates every function (example inputs or a file)."""
    arrays, tables, entries = [], [], []
    for signature, example in zip(signatures, examples, strict=True):
        names = []
        for port, values in zip(signature.inputs, example, strict=True):
            name = f"{signature.name}_{port.name}"
            arrays.append(f"/* {port.name}[{port.size}]: {port.meaning} */")
            arrays.append(_array(name, values))
            names.append(name)
        tables.append(
            f"static const casadi_real* {signature.name}_example[] = {{{', '.join(names)}}};"
        )
        f = signature.name
        entries.append(
            f'    {{"{f}", {f}, {f}_work, {f}_n_in, {f}_n_out, {f}_sparsity_in, '
            f"{f}_sparsity_out, {f}_name_out, {f}_checkout, {f}_release, {f}_example}},"
        )
    return _MAIN.format(
        title=title,
        command=command,
        stem=stem,
        arrays="\n".join(arrays),
        tables="\n".join(tables),
        entries="\n".join(entries),
        first=signatures[0].name,
    )


_MAIN = """\
/* Example program for the rotoropt C export: {title}
 * Build:  {command}
 * Run:    ./example                  evaluate every function on the example inputs below
 *         ./example FUNCTION FILE    read FUNCTION's inputs from FILE (all inputs in order,
 *                                    whitespace-separated numbers) and evaluate it
 * Output: one line per output entry: "function output index value" (%.17g, exact doubles).
 * See {stem}.h for the inputs and outputs of each function.
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "{stem}.h"

typedef struct {{
    const char* name;
    int (*eval)(const casadi_real**, casadi_real**, casadi_int*, casadi_real*, int);
    int (*work)(casadi_int*, casadi_int*, casadi_int*, casadi_int*);
    casadi_int (*n_in)(void);
    casadi_int (*n_out)(void);
    const casadi_int* (*sparsity_in)(casadi_int);
    const casadi_int* (*sparsity_out)(casadi_int);
    const char* (*name_out)(casadi_int);
    int (*checkout)(void);
    void (*release)(int);
    const casadi_real** example;
}} entry_t;

/* ---- example inputs (the values rotoropt used; edit them) ---- */
{arrays}

{tables}

static const entry_t FUNCTIONS[] = {{
{entries}
}};
static const int N_FUNCTIONS = (int)(sizeof(FUNCTIONS) / sizeof(FUNCTIONS[0]));

/* Every input and output is a dense column: nrow * ncol doubles. */
static casadi_int numel(const casadi_int* sparsity) {{ return sparsity[0] * sparsity[1]; }}

/* Evaluate f on inputs[i] and print every output entry. Returns 0 on success. */
static int evaluate(const entry_t* f, const casadi_real** inputs) {{
    casadi_int n_arg, n_res, n_iw, n_w, i, k;
    const casadi_real** arg;
    casadi_real** res;
    casadi_int* iw;
    casadi_real* w;
    int mem, status;
    f->work(&n_arg, &n_res, &n_iw, &n_w);
    arg = calloc((size_t)n_arg + 1, sizeof(*arg));
    res = calloc((size_t)n_res + 1, sizeof(*res));
    iw = calloc((size_t)n_iw + 1, sizeof(*iw));
    w = calloc((size_t)n_w + 1, sizeof(*w));
    if (!arg || !res || !iw || !w) return 1;
    for (i = 0; i < f->n_in(); ++i) arg[i] = inputs[i];
    for (i = 0; i < f->n_out(); ++i) res[i] = calloc((size_t)numel(f->sparsity_out(i)) + 1,
                                                     sizeof(casadi_real));
    mem = f->checkout();
    status = f->eval(arg, res, iw, w, mem);
    f->release(mem);
    for (i = 0; status == 0 && i < f->n_out(); ++i)
        for (k = 0; k < numel(f->sparsity_out(i)); ++k)
            printf("%s %s %lld %.17g\\n", f->name, f->name_out(i), (long long)k, res[i][k]);
    for (i = 0; i < f->n_out(); ++i) free(res[i]);
    free(arg); free(res); free(iw); free(w);
    if (status != 0) fprintf(stderr, "%s returned %d\\n", f->name, status);
    return status != 0;
}}

/* Read all inputs of f from a file of whitespace-separated numbers. */
static int evaluate_file(const entry_t* f, const char* path) {{
    FILE* file = fopen(path, "r");
    casadi_real* values[64];
    casadi_int n = f->n_in(), i, k;
    int status = 0;
    double extra;
    if (!file) {{ fprintf(stderr, "cannot open %s\\n", path); return 2; }}
    if (n > 64) {{ fclose(file); return 2; }}
    for (i = 0; i < n; ++i) {{
        values[i] = calloc((size_t)numel(f->sparsity_in(i)) + 1, sizeof(casadi_real));
        for (k = 0; k < numel(f->sparsity_in(i)); ++k)
            if (fscanf(file, "%lf", &values[i][k]) != 1) status = 2;
    }}
    if (status == 0 && fscanf(file, "%lf", &extra) == 1) status = 2;
    fclose(file);
    if (status != 0) fprintf(stderr, "%s: wrong number of values for %s\\n", path, f->name);
    else status = evaluate(f, (const casadi_real**)values);
    for (i = 0; i < n; ++i) free(values[i]);
    return status;
}}

int main(int argc, char** argv) {{
    int i, status = 0;
    if (argc == 1) {{
        for (i = 0; i < N_FUNCTIONS; ++i) status |= evaluate(&FUNCTIONS[i], FUNCTIONS[i].example);
        return status;
    }}
    if (argc == 3)
        for (i = 0; i < N_FUNCTIONS; ++i)
            if (strcmp(argv[1], FUNCTIONS[i].name) == 0)
                return evaluate_file(&FUNCTIONS[i], argv[2]);
    fprintf(stderr, "usage: %s [FUNCTION FILE], FUNCTION one of:", argv[0]);
    for (i = 0; i < N_FUNCTIONS; ++i) fprintf(stderr, " %s", FUNCTIONS[i].name);
    fprintf(stderr, " (e.g. {first})\\n");
    return 2;
}}
"""


def makefile(stem: str) -> str:
    """A Makefile that builds ``example`` (``make``; ``CC`` and ``CFLAGS`` may be overridden)."""
    return (
        "CC ?= cc\n"
        "CFLAGS ?= -O2 -std=c99\n\n"
        f"example: main.c {stem}.c {stem}.h\n"
        f"\t$(CC) $(CFLAGS) -o example main.c {stem}.c -lm\n\n"
        "clean:\n\trm -f example\n\n.PHONY: clean\n"
    )


def readme(title: str, stem: str, signatures, command: str) -> str:
    """README.txt: what is in the directory and how to build it."""
    lines = [
        f"rotoropt C export: {title}",
        "",
        f"{stem}.c, {stem}.h",
        "    generated by CasADi; the header comment documents every input and output",
        "    (size, meaning, unit) and the calling convention",
        "main.c",
        "    example program (example inputs, or inputs read from a file)",
        "",
        "Build (or run `make`):",
        f"    {command}",
        "Run:",
        "    ./example",
        "",
        "Functions:",
    ]
    for signature in signatures:
        rate = f", {signature.rate:g} Hz" if signature.rate else ""
        lines.append(f"    {signature}")
        lines.append(f"        {signature.summary}{rate}")
    return "\n".join(lines) + "\n"
