/* The MAPF refiner's search in C: one robot's earliest path through space and time, past
 * every other robot's path (refine.py).
 *
 * refine.py's Python search is the same algorithm step for step (the same heap order, the
 * same tests), so a build without a compiler refines to the same plans.
 *
 * States are (step t, cell), key t * n + cell. The heap pops the least f = t + hops to the
 * goal, then the later step, then the lower cell; a state is pushed once (seen[key] == sid).
 * Every array is int32 and checked for its length here (the buffer protocol: no raw
 * addresses).
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <stdint.h>
#include <stdlib.h>

typedef struct {
    int64_t f, t, cell; /* the order: f, then the later t, then the lower cell */
} Item;

static int before(const Item *a, const Item *b) {
    if (a->f != b->f)
        return a->f < b->f;
    if (a->t != b->t)
        return a->t > b->t;
    return a->cell < b->cell;
}

typedef struct {
    Item *items;
    Py_ssize_t n, cap;
} Heap;

static int push(Heap *h, Item it) {
    if (h->n == h->cap) {
        Py_ssize_t cap = h->cap ? 2 * h->cap : 1024;
        Item *grown = realloc(h->items, sizeof(Item) * (size_t)cap);
        if (!grown)
            return -1;
        h->items = grown;
        h->cap = cap;
    }
    Py_ssize_t i = h->n++;
    while (i > 0) {
        Py_ssize_t up = (i - 1) / 2;
        if (!before(&it, &h->items[up]))
            break;
        h->items[i] = h->items[up];
        i = up;
    }
    h->items[i] = it;
    return 0;
}

static Item pop(Heap *h) {
    Item top = h->items[0], last = h->items[--h->n];
    Py_ssize_t i = 0;
    for (;;) {
        Py_ssize_t c = 2 * i + 1;
        if (c >= h->n)
            break;
        if (c + 1 < h->n && before(&h->items[c + 1], &h->items[c]))
            c++;
        if (!before(&h->items[c], &last))
            break;
        h->items[i] = h->items[c];
        i = c;
    }
    if (h->n > 0)
        h->items[i] = last;
    return top;
}

static int sized(Py_buffer *b, const char *name, Py_ssize_t count) {
    if (b->len != count * (Py_ssize_t)sizeof(int32_t) || b->itemsize != sizeof(int32_t)) {
        PyErr_Format(PyExc_ValueError, "spacetime.earliest: %s has %zd bytes of %zd-byte items, "
                     "expected %zd int32", name, b->len, b->itemsize, count);
        return 0;
    }
    return 1;
}

/* earliest(indptr, indices, dist, occ, parked, seen, came, out, n, steps, start, goal, bound,
 *          sid, max_expanded) -> cells written to out (start first), or 0 if none found */
static PyObject *earliest(PyObject *self, PyObject *args) {
    Py_buffer b_indptr, b_indices, b_dist, b_occ, b_parked, b_seen, b_came, b_out;
    Py_ssize_t n, steps, start, goal, bound, sid, max_expanded;
    if (!PyArg_ParseTuple(args, "y*y*y*y*y*w*w*w*nnnnnnn", &b_indptr, &b_indices, &b_dist,
                          &b_occ, &b_parked, &b_seen, &b_came, &b_out, &n, &steps, &start,
                          &goal, &bound, &sid, &max_expanded))
        return NULL;
    Py_buffer *all[] = {&b_indptr, &b_indices, &b_dist, &b_occ, &b_parked, &b_seen, &b_came,
                        &b_out};
    PyObject *result = NULL;
    Heap h = {NULL, 0, 0};
    Py_ssize_t span = n * steps;
    if (n <= 0 || steps <= 0 || start < 0 || start >= n || goal < 0 || goal >= n) {
        PyErr_SetString(PyExc_ValueError, "spacetime.earliest: a cell out of range");
        goto done;
    }
    if (!sized(&b_indptr, "indptr", n + 1) || !sized(&b_dist, "dist", n) ||
        !sized(&b_occ, "occ", span) || !sized(&b_parked, "parked", n) ||
        !sized(&b_seen, "seen", span) || !sized(&b_came, "came", span) ||
        !sized(&b_out, "out", steps))
        goto done;
    const int32_t *indptr = b_indptr.buf, *indices = b_indices.buf, *d = b_dist.buf,
                  *occ = b_occ.buf, *parked = b_parked.buf;
    int32_t *seen = b_seen.buf, *came = b_came.buf, *out = b_out.buf;
    Py_ssize_t n_indices = b_indices.len / (Py_ssize_t)sizeof(int32_t);
    if (indptr[0] != 0 || indptr[n] != n_indices) {
        PyErr_SetString(PyExc_ValueError, "spacetime.earliest: indptr does not span indices");
        goto done;
    }
    int failed = 0;
    Py_ssize_t found_t = -1;
    Py_BEGIN_ALLOW_THREADS
    seen[start] = (int32_t)sid;
    failed = push(&h, (Item){d[start], 0, start});
    Py_ssize_t expanded = 0;
    while (!failed && h.n > 0 && expanded < max_expanded) {
        Item it = pop(&h);
        if (it.f >= bound)
            break;
        Py_ssize_t t = it.t, c = it.cell;
        expanded++;
        if (c == goal) { /* it stays: nobody else may come in later */
            Py_ssize_t s = t;
            while (s < steps && occ[s * n + c] < 0)
                s++;
            if (s == steps) {
                found_t = t;
                break;
            }
        }
        Py_ssize_t t1 = t + 1, here = t * n + c;
        int32_t mover = occ[t1 * n + c]; /* who stands in c next step */
        if (parked[c] >= 0 && t1 >= parked[c])
            mover = occ[(Py_ssize_t)parked[c] * n + c];
        for (Py_ssize_t k = indptr[c]; k <= indptr[c + 1]; k++) {
            Py_ssize_t v = k < indptr[c + 1] ? indices[k] : c;
            Py_ssize_t key = t1 * n + v;
            if (seen[key] == sid || t1 + d[v] >= bound)
                continue;
            Py_ssize_t since = parked[v];
            if (occ[key] >= 0 || (since >= 0 && since <= t1))
                continue; /* taken then */
            if (v != c && mover >= 0) {
                int32_t was = (since >= 0 && since <= t) ? occ[since * n + v] : occ[here - c + v];
                if (was == mover)
                    continue; /* a swap with the robot coming the other way */
            }
            seen[key] = (int32_t)sid;
            came[key] = (int32_t)here;
            if (push(&h, (Item){t1 + d[v], t1, v})) {
                failed = 1;
                break;
            }
        }
    }
    if (found_t >= 0) { /* the path, start first */
        Py_ssize_t key = found_t * n + goal;
        for (Py_ssize_t s = found_t; s >= 0; s--) {
            out[s] = (int32_t)(key % n);
            key = came[key];
        }
    }
    Py_END_ALLOW_THREADS
    if (failed)
        result = PyErr_NoMemory();
    else
        result = PyLong_FromSsize_t(found_t + 1);
done:
    free(h.items);
    for (size_t i = 0; i < sizeof(all) / sizeof(all[0]); i++)
        PyBuffer_Release(all[i]);
    return result;
}

static PyMethodDef methods[] = {
    {"earliest", earliest, METH_VARARGS,
     "earliest(indptr, indices, dist, occ, parked, seen, came, out, n, steps, start, goal, "
     "bound, sid, max_expanded): one robot's earliest path past the others (int32 arrays; see "
     "spacetime.c); the number of cells written to out, start first, or 0."},
    {NULL, NULL, 0, NULL}};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "spacetime",
                                    "The MAPF refiner's search (see spacetime.c).", -1, methods};

PyMODINIT_FUNC PyInit_spacetime(void) { return PyModule_Create(&module); }
