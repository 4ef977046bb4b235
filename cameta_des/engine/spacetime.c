/* LaCAM's two searches in C: one robot's earliest path through space and time past every
 * other robot's path (refine.py), and the scattered paths (scatter.py).
 *
 * The Python modules run the same algorithms step for step (the same heap orders, the same
 * tests), so a build without a compiler plans the same.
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
#include <string.h>
#include <time.h>

#include "../heap.h"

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

DEFINE_HEAP(Heap, Item, before, 1024)

static int sized(Py_buffer *b, const char *name, Py_ssize_t count) {
    if (b->len != count * (Py_ssize_t)sizeof(int32_t) || b->itemsize != sizeof(int32_t)) {
        PyErr_Format(PyExc_ValueError, "spacetime.earliest: %s has %zd bytes of %zd-byte items, "
                     "expected %zd int32", name, b->len, b->itemsize, count);
        return 0;
    }
    return 1;
}

/* ---- earliest (refine.py) ---- */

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
    failed = Heap_push(&h, (Item){d[start], 0, start});
    Py_ssize_t expanded = 0;
    while (!failed && h.n > 0 && expanded < max_expanded) {
        Item it = Heap_pop(&h);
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
            if (Heap_push(&h, (Item){t1 + d[v], t1, v})) {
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

/* ---- scatter (scatter.py): each robot's path with the fewest meetings within a margin ---- */

typedef struct { /* (t * n + cell) -> the first robot there then (-1: none): open addressing */
    int64_t *keys;
    int32_t *heads;
    Py_ssize_t cap, used;
} Table;

static Py_ssize_t slot(const Table *tb, int64_t key) {
    uint64_t h = (uint64_t)key * 0x9E3779B97F4A7C15ull;
    Py_ssize_t i = (Py_ssize_t)(h >> 20) & (tb->cap - 1);
    while (tb->keys[i] != -1 && tb->keys[i] != key)
        i = (i + 1) & (tb->cap - 1);
    return i;
}

static int32_t head_of(const Table *tb, int64_t key) {
    Py_ssize_t i = slot(tb, key);
    return tb->keys[i] == key ? tb->heads[i] : -1;
}

static int grow(Table *tb) {
    Table old = *tb;
    tb->cap = old.cap ? 2 * old.cap : 1 << 16;
    tb->keys = malloc(sizeof(int64_t) * (size_t)tb->cap);
    tb->heads = malloc(sizeof(int32_t) * (size_t)tb->cap);
    if (!tb->keys || !tb->heads)
        return -1;
    for (Py_ssize_t i = 0; i < tb->cap; i++)
        tb->keys[i] = -1;
    for (Py_ssize_t i = 0; i < old.cap; i++)
        if (old.keys[i] != -1) {
            Py_ssize_t j = slot(tb, old.keys[i]);
            tb->keys[j] = old.keys[i];
            tb->heads[j] = old.heads[i];
        }
    free(old.keys);
    free(old.heads);
    return 0;
}

static int set_head(Table *tb, int64_t key, int32_t head) {
    if (head < 0) { /* remove the key (backward-shift deletion keeps probes whole) */
        Py_ssize_t i = slot(tb, key);
        if (tb->keys[i] != key)
            return 0;
        tb->used--;
        for (Py_ssize_t j = (i + 1) & (tb->cap - 1); tb->keys[j] != -1;
             j = (j + 1) & (tb->cap - 1)) {
            uint64_t h = (uint64_t)tb->keys[j] * 0x9E3779B97F4A7C15ull;
            Py_ssize_t home = (Py_ssize_t)(h >> 20) & (tb->cap - 1);
            if (((j - home) & (tb->cap - 1)) >= ((j - i) & (tb->cap - 1))) {
                tb->keys[i] = tb->keys[j];
                tb->heads[i] = tb->heads[j];
                i = j;
            }
        }
        tb->keys[i] = -1;
        return 0;
    }
    if (2 * (tb->used + 1) > tb->cap && grow(tb))
        return -1;
    Py_ssize_t i = slot(tb, key);
    if (tb->keys[i] != key) {
        tb->keys[i] = key;
        tb->used++;
    }
    tb->heads[i] = head;
    return 0;
}

typedef struct {
    int64_t m, f, cell, parent; /* the order: meetings, f, cell, parent */
} Node;

static int node_before(const Node *a, const Node *b) {
    if (a->m != b->m)
        return a->m < b->m;
    if (a->f != b->f)
        return a->f < b->f;
    if (a->cell != b->cell)
        return a->cell < b->cell;
    return a->parent < b->parent;
}

DEFINE_HEAP(NodeHeap, Node, node_before, 1024)

typedef struct {
    const int32_t *indptr, *indices, *dist, *starts, *goals;
    Py_ssize_t n, robots, longest;
    int32_t *path, *len, *next, *ended, *parent, *stamp;
    int32_t gen;
    Table body;
    NodeHeap heap;
} Scatter;

static int32_t *path_of(Scatter *sc, Py_ssize_t i) { return sc->path + i * sc->longest; }

/* meetings of a move from v to u at step t: robots in u then, one coming the other way, a
 * robot whose path ended in u */
static int64_t meet(Scatter *sc, Py_ssize_t v, Py_ssize_t u, Py_ssize_t t) {
    int64_t m = 0;
    Py_ssize_t n = sc->n, t1 = t + 1;
    for (int32_t j = head_of(&sc->body, t1 * n + u); j >= 0; j = sc->next[j * sc->longest + t1])
        m++;
    for (int32_t j = head_of(&sc->body, t * n + u); j >= 0; j = sc->next[j * sc->longest + t])
        if (t1 < sc->len[j] && path_of(sc, j)[t1] == v)
            m++;
    if (sc->ended[u] >= 0 && sc->ended[u] <= t)
        m++;
    return m;
}

static int enroll(Scatter *sc, Py_ssize_t i) {
    int32_t *p = path_of(sc, i);
    for (Py_ssize_t t = 0; t < sc->len[i]; t++) {
        int64_t key = t * sc->n + p[t];
        sc->next[i * sc->longest + t] = head_of(&sc->body, key);
        if (set_head(&sc->body, key, (int32_t)i))
            return -1;
    }
    if (sc->len[i] > 0)
        sc->ended[p[sc->len[i] - 1]] = sc->len[i] - 1;
    return 0;
}

static int clear(Scatter *sc, Py_ssize_t i) {
    int32_t *p = path_of(sc, i);
    for (Py_ssize_t t = 0; t < sc->len[i]; t++) {
        int64_t key = t * sc->n + p[t];
        int32_t j = head_of(&sc->body, key), prev = -1;
        while (j != (int32_t)i) {
            prev = j;
            j = sc->next[j * sc->longest + t];
        }
        int32_t after = sc->next[i * sc->longest + t];
        if (prev < 0) {
            if (set_head(&sc->body, key, after))
                return -1;
        } else
            sc->next[prev * sc->longest + t] = after;
    }
    if (sc->len[i] > 0)
        sc->ended[p[sc->len[i] - 1]] = -1;
    return 0;
}

/* robot i's path with the fewest meetings, then the shortest, within the margin: 1 if found
 * (into its row of path), 0 if none, -1 out of memory */
static int search(Scatter *sc, Py_ssize_t i, Py_ssize_t margin) {
    Py_ssize_t n = sc->n, s = sc->starts[i], g = sc->goals[i];
    const int32_t *d = sc->dist + i * n;
    Py_ssize_t bound = d[s] + margin;
    sc->gen++;
    sc->heap.n = 0;
    if (NodeHeap_push(&sc->heap, (Node){0, d[s], s, s}))
        return -1;
    while (sc->heap.n > 0) {
        Node it = NodeHeap_pop(&sc->heap);
        Py_ssize_t v = it.cell;
        if (sc->stamp[v] == sc->gen)
            continue;
        sc->stamp[v] = sc->gen;
        sc->parent[v] = (int32_t)it.parent;
        if (v == g) {
            Py_ssize_t t = it.f - d[v], k = t;
            int32_t *p = path_of(sc, i);
            for (Py_ssize_t c = v;; c = sc->parent[c]) {
                p[k--] = (int32_t)c;
                if (c == s)
                    break;
            }
            sc->len[i] = (int32_t)(t + 1);
            return 1;
        }
        Py_ssize_t t = it.f - d[v], t1 = t + 1;
        for (Py_ssize_t k = sc->indptr[v]; k < sc->indptr[v + 1]; k++) {
            Py_ssize_t u = sc->indices[k], f1 = d[u] + t1;
            if (u == s || f1 > bound || sc->stamp[u] == sc->gen)
                continue;
            if (NodeHeap_push(&sc->heap, (Node){it.m + meet(sc, v, u, t), f1, u, v}))
                return -1;
        }
    }
    return 0;
}

static int64_t meetings(Scatter *sc) {
    int64_t m = 0;
    for (Py_ssize_t i = 0; i < sc->robots; i++) {
        int32_t *p = path_of(sc, i);
        for (Py_ssize_t t = 0; t + 1 < sc->len[i]; t++)
            m += meet(sc, p[t], p[t + 1], t) - 1;
    }
    return m;
}

static double now_s(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

/* scatter(indptr, indices, dist, starts, goals, orders, margin, seconds, out, lengths) ->
 * rounds run; each robot's path into its row of out (longest cells), its length in lengths
 * (0: not planned) */
static PyObject *scatter(PyObject *self, PyObject *args) {
    Py_buffer b[8];
    Py_ssize_t margin;
    double seconds;
    if (!PyArg_ParseTuple(args, "y*y*y*y*y*y*ndw*w*", &b[0], &b[1], &b[2], &b[3], &b[4], &b[5],
                          &margin, &seconds, &b[6], &b[7]))
        return NULL;
    PyObject *result = NULL;
    Scatter sc = {0};
    int32_t *best = NULL, *best_len = NULL;
    Py_ssize_t n = b[0].len / 4 - 1, robots = b[3].len / 4;
    Py_ssize_t rounds = robots ? b[5].len / 4 / robots : 0;
    for (int k = 0; k < 8; k++)
        if (b[k].itemsize != 4) {
            PyErr_SetString(PyExc_ValueError, "spacetime.scatter: arrays must be int32");
            goto done;
        }
    if (n < 1 || b[2].len != 4 * robots * n || b[4].len != 4 * robots ||
        b[5].len != 4 * rounds * robots || b[7].len != 4 * robots || margin < 0 ||
        (robots && b[6].len % (4 * robots))) {
        PyErr_SetString(PyExc_ValueError, "spacetime.scatter: array sizes do not agree");
        goto done;
    }
    sc.indptr = b[0].buf;
    sc.indices = b[1].buf;
    sc.dist = b[2].buf;
    sc.starts = b[3].buf;
    sc.goals = b[4].buf;
    sc.n = n;
    sc.robots = robots;
    sc.longest = robots ? b[6].len / 4 / robots : 0;
    if (sc.indptr[0] != 0 || sc.indptr[n] != b[1].len / 4) {
        PyErr_SetString(PyExc_ValueError, "spacetime.scatter: indptr does not span indices");
        goto done;
    }
    for (Py_ssize_t i = 0; i < robots; i++) {
        Py_ssize_t s = sc.starts[i], g = sc.goals[i];
        if (s < 0 || s >= n || g < 0 || g >= n ||
            sc.dist[i * n + s] + margin + 1 > sc.longest) {
            PyErr_SetString(PyExc_ValueError, "spacetime.scatter: a start or goal out of range, "
                            "or out too short");
            goto done;
        }
    }
    const int32_t *orders = b[5].buf;
    Py_ssize_t cells = robots * sc.longest;
    sc.path = calloc((size_t)cells + 1, 4);
    sc.next = calloc((size_t)cells + 1, 4);
    sc.len = calloc((size_t)robots + 1, 4);
    best = calloc((size_t)cells + 1, 4);
    best_len = calloc((size_t)robots + 1, 4);
    sc.ended = malloc(4 * (size_t)n);
    sc.parent = malloc(4 * (size_t)n);
    sc.stamp = calloc((size_t)n, 4);
    int failed = !sc.path || !sc.next || !sc.len || !best || !best_len || !sc.ended ||
                 !sc.parent || !sc.stamp || grow(&sc.body);
    Py_ssize_t ran = 0;
    if (!failed) {
        Py_BEGIN_ALLOW_THREADS
        for (Py_ssize_t c = 0; c < n; c++)
            sc.ended[c] = -1;
        double deadline = now_s() + seconds;
        int64_t before = -1;
        int cut = 0;
        for (Py_ssize_t r = 0; r < rounds && !failed && !cut; r++) {
            ran++;
            for (Py_ssize_t k = 0; k < robots; k++) {
                if (now_s() > deadline) { /* the paths as they are (each is whole) */
                    memcpy(best, sc.path, 4 * (size_t)cells);
                    memcpy(best_len, sc.len, 4 * (size_t)robots);
                    cut = 1;
                    break;
                }
                Py_ssize_t i = orders[r * robots + k];
                if (clear(&sc, i) || search(&sc, i, margin) < 0 || enroll(&sc, i)) {
                    failed = 1;
                    break;
                }
            }
            if (failed || cut)
                break;
            int64_t m = meetings(&sc);
            if (before >= 0 && m >= before)
                break; /* (the round before was as good: keep it) */
            memcpy(best, sc.path, 4 * (size_t)cells);
            memcpy(best_len, sc.len, 4 * (size_t)robots);
            if (m == 0)
                break;
            before = m;
        }
        if (!failed) {
            memcpy(b[6].buf, best, 4 * (size_t)cells);
            memcpy(b[7].buf, best_len, 4 * (size_t)robots);
        }
        Py_END_ALLOW_THREADS
    }
    result = failed ? PyErr_NoMemory() : PyLong_FromSsize_t(ran);
done:
    free(sc.path);
    free(sc.next);
    free(sc.len);
    free(best);
    free(best_len);
    free(sc.ended);
    free(sc.parent);
    free(sc.stamp);
    free(sc.body.keys);
    free(sc.body.heads);
    free(sc.heap.items);
    for (int k = 0; k < 8; k++)
        PyBuffer_Release(&b[k]);
    return result;
}

static PyMethodDef methods[] = {
    {"earliest", earliest, METH_VARARGS,
     "earliest(indptr, indices, dist, occ, parked, seen, came, out, n, steps, start, goal, "
     "bound, sid, max_expanded): one robot's earliest path past the others (int32 arrays; see "
     "spacetime.c); the number of cells written to out, start first, or 0."},
    {"scatter", scatter, METH_VARARGS,
     "scatter(indptr, indices, dist, starts, goals, orders, margin, seconds, out, lengths): "
     "each robot's path with the fewest meetings within the margin (int32 arrays; see "
     "spacetime.c); the rounds run."},
    {NULL, NULL, 0, NULL}};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "spacetime",
                                    "LaCAM's searches (see spacetime.c).", -1, methods};

PyMODINIT_FUNC PyInit_spacetime(void) { return PyModule_Create(&module); }
