/* The local planner's detour search in C: A* on the cell graph (scipy's CSR arrays) that
 * enters no blocked cell, bounded by its expansions.
 *
 * routing.py's Python search is the same algorithm step for step (the same heuristic, heap
 * order and relaxation), so a build without a compiler finds the same paths.
 *
 * Heuristic: the unobstructed distance (Manhattan for 4-connectivity, octile for 8), exact on
 * an empty floor and admissible everywhere: no distance field per goal is needed. The heap
 * pops the least f = g + h, then the greater g, then the lower cell. Work arrays live in the
 * caller (a generation stamp per cell: nothing is cleared between calls).
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <stdint.h>
#include <stdlib.h>

#include "heap.h"

#define AT(x, type) ((type)(uintptr_t)(x))

typedef struct {
    double f, g;
    int32_t cell;
} Item;

static int before(const Item *a, const Item *b) {
    if (a->f != b->f)
        return a->f < b->f;
    if (a->g != b->g)
        return a->g > b->g;
    return a->cell < b->cell;
}

DEFINE_HEAP(Heap, Item, before, 256)

static double heuristic(const int64_t *xy, int octile, int32_t a, int32_t b) {
    double dx = (double)llabs(xy[2 * a] - xy[2 * b]), dy = (double)llabs(xy[2 * a + 1] - xy[2 * b + 1]);
    if (!octile)
        return dx + dy;
    double lo = dx < dy ? dx : dy;
    return (dx + dy) + (M_SQRT2 - 2.0) * lo;
}

/* avoiding(indptr, indices, weights, xy, octile, blocked, g, came, stamp, gen, start, goal,
 *          max_expanded, out) -> cells written to out (goal first), or 0 if none found */
static PyObject *avoiding(PyObject *self, PyObject *args) {
    unsigned long long a_indptr, a_indices, a_weights, a_xy, a_blocked, a_g, a_came, a_stamp,
        a_out;
    int octile;
    long gen, start, goal, max_expanded;
    if (!PyArg_ParseTuple(args, "KKKKiKKKKllllK", &a_indptr, &a_indices, &a_weights, &a_xy,
                          &octile, &a_blocked, &a_g, &a_came, &a_stamp, &gen, &start, &goal,
                          &max_expanded, &a_out))
        return NULL;
    (void)a_out;
    const int32_t *indptr = AT(a_indptr, const int32_t *), *indices = AT(a_indices, const int32_t *);
    const double *w = AT(a_weights, const double *);
    const int64_t *xy = AT(a_xy, const int64_t *);
    const uint8_t *blocked = AT(a_blocked, const uint8_t *);
    double *g = AT(a_g, double *);
    int32_t *came = AT(a_came, int32_t *), *stamp = AT(a_stamp, int32_t *);
    long max_exp = max_expanded;
    long found = 0;
    int failed = 0;
    Heap h = {NULL, 0, 0};
    Py_BEGIN_ALLOW_THREADS
    stamp[start] = (int32_t)gen;
    g[start] = 0.0;
    came[start] = (int32_t)start;
    failed = Heap_push(&h, (Item){heuristic(xy, octile, (int32_t)start, (int32_t)goal), 0.0,
                                 (int32_t)start});
    while (!failed && h.n > 0 && max_exp > 0) {
        max_exp--;
        Item it = Heap_pop(&h);
        int32_t c = it.cell;
        if (c == goal) {
            found = 1;
            break;
        }
        if (it.g > g[c])
            continue;
        for (int32_t k = indptr[c]; k < indptr[c + 1]; k++) {
            int32_t nb = indices[k];
            if (blocked[nb])
                continue;
            double ng = it.g + w[k];
            if (stamp[nb] != gen || ng < g[nb] - 1e-12) {
                stamp[nb] = (int32_t)gen;
                g[nb] = ng;
                came[nb] = c;
                if (Heap_push(&h, (Item){ng + heuristic(xy, octile, nb, (int32_t)goal), ng, nb})) {
                    failed = 1;
                    break;
                }
            }
        }
    }
    Py_END_ALLOW_THREADS
    free(h.items);
    if (failed)
        return PyErr_NoMemory();
    if (!found)
        return PyLong_FromLong(0);
    /* the path, goal first, into out (room for every cell) */
    int32_t *out = AT(a_out, int32_t *);
    long n = 0;
    int32_t c = (int32_t)goal;
    out[n++] = c;
    while (c != start) {
        c = came[c];
        out[n++] = c;
    }
    return PyLong_FromLong(n);
}

static PyMethodDef methods[] = {
    {"avoiding", avoiding, METH_VARARGS,
     "avoiding(indptr, indices, weights, xy, octile, blocked, g, came, stamp, gen, start, goal, "
     "max_expanded, out): a shortest path entering no blocked cell (array addresses; see "
     "gridsearch.c); the number of cells written to out, goal first, or 0."},
    {NULL, NULL, 0, NULL}};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "gridsearch",
                                    "The local planner's detour search (see gridsearch.c).", -1,
                                    methods};

PyMODINIT_FUNC PyInit_gridsearch(void) { return PyModule_Create(&module); }
