/* The floor as a network of first-come-first-served queues (queueing.py's network_leave,
 * which this is, event for event: the same events in the same order, so the same times;
 * tested equal). The planner's predictor runs it for every candidate route (graph.py's
 * eta_network): for a 1000-robot fleet (18,769 stays) about 22 ms a network compiled by
 * mypyc, 2.5-3.5 ms here (measured beside a training run on the same two cores).
 *
 * Stay e is robot r's visit of floor node node[e] (robot r's stays are first[r] ..
 * first[r + 1] - 1, along its route); once in, it lasts dur[e]. Every robot stands in its
 * first node from the start (its stay there ends at start[r] + dur[first[r]]). A stay that
 * ends asks for the robot's next node (in at once if one of its servers[v] servers is free,
 * else queued there), and frees its own node's server: the first stay queued there goes in.
 * Events (a stay ends) are taken by time, ties in the order they were made. Writes each
 * stay's leave time and its wait to enter. The buffers are raw addresses of contiguous
 * arrays: node, first and servers int64, start and dur float64, leave and wait float64. */

#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <stdint.h>

typedef struct {
    double t;
    int32_t made, stay; /* (a fleet's stays and events fit in 32 bits) */
} Event;

static inline int before(const Event *a, const Event *b) {
    return a->t < b->t || (a->t == b->t && a->made < b->made);
}

static inline void push(Event *heap, int64_t *n, Event ev) {
    int64_t i = (*n)++;
    while (i > 0) {
        int64_t up = (i - 1) / 2;
        if (!before(&ev, &heap[up]))
            break;
        heap[i] = heap[up];
        i = up;
    }
    heap[i] = ev;
}

static inline Event pop(Event *heap, int64_t *n) {
    Event top = heap[0], last = heap[--(*n)];
    int64_t i = 0;
    for (;;) {
        int64_t c = 2 * i + 1;
        if (c >= *n)
            break;
        if (c + 1 < *n && before(&heap[c + 1], &heap[c]))
            c++;
        if (!before(&heap[c], &last))
            break;
        heap[i] = heap[c];
        i = c;
    }
    if (*n > 0)
        heap[i] = last;
    return top;
}

static PyObject *leave(PyObject *self, PyObject *args) {
    Py_ssize_t n, robots, floors;
    unsigned long long a[7];
    if (!PyArg_ParseTuple(args, "nnnKKKKKKK", &n, &robots, &floors, &a[0], &a[1], &a[2], &a[3],
                          &a[4], &a[5], &a[6]))
        return NULL;
    if (n >= INT32_MAX / 4) {
        PyErr_SetString(PyExc_ValueError, "too many stays for the network of queues");
        return NULL;
    }
#define AT(i, type) ((type)(uintptr_t)a[i])
    const int64_t *node = AT(0, const int64_t *), *first = AT(3, const int64_t *);
    const double *start = AT(1, const double *), *dur = AT(2, const double *);
    const int64_t *servers = AT(4, const int64_t *);
    double *out = AT(5, double *), *wait = AT(6, double *);
#undef AT
    size_t ns = (size_t)(n > 0 ? n : 1), nf = (size_t)(floors > 0 ? floors : 1);
    Event *heap = PyMem_RawMalloc(sizeof(Event) * ns);
    int64_t *free_ = PyMem_RawMalloc(sizeof(int64_t) * nf);
    int64_t *head = PyMem_RawMalloc(sizeof(int64_t) * nf); /* each node's queue: a list */
    int64_t *tail = PyMem_RawMalloc(sizeof(int64_t) * nf);
    int64_t *next = PyMem_RawMalloc(sizeof(int64_t) * ns);
    int64_t *last = PyMem_RawMalloc(sizeof(int64_t) * ns); /* its robot's last stay */
    double *asked = PyMem_RawMalloc(sizeof(double) * ns);
    if (!heap || !free_ || !head || !tail || !next || !last || !asked) {
        PyMem_RawFree(heap), PyMem_RawFree(free_), PyMem_RawFree(head), PyMem_RawFree(tail);
        PyMem_RawFree(next), PyMem_RawFree(last), PyMem_RawFree(asked);
        return PyErr_NoMemory();
    }
    Py_BEGIN_ALLOW_THREADS
    int64_t size = 0, made = 0;
    for (Py_ssize_t v = 0; v < floors; v++) {
        free_[v] = servers[v];
        head[v] = tail[v] = -1;
    }
    for (Py_ssize_t e = 0; e < n; e++)
        out[e] = wait[e] = 0.0;
    /* the first stays, in robot order (a heap built of them in that order pops as Python's
     * heapify of the same list does: by time, then order made) */
    for (Py_ssize_t r = 0; r < robots; r++) {
        int64_t lo = first[r], hi = first[r + 1];
        if (lo == hi)
            continue;
        for (int64_t e = lo; e < hi; e++)
            last[e] = hi - 1;
        free_[node[lo]]--;
        Event ev = {start[r] + dur[lo], (int32_t)made++, (int32_t)lo};
        push(heap, &size, ev);
    }
    while (size > 0) {
        Event ev = pop(heap, &size);
        const double t = ev.t;
        const int64_t e = ev.stay;
        out[e] = t;
        if (e < last[e]) { /* it asks for its next node */
            const int64_t f = e + 1, v = node[f];
            if (free_[v] > 0) {
                free_[v]--;
                Event in = {t + dur[f], (int32_t)made++, (int32_t)f};
                push(heap, &size, in);
            } else {
                asked[f] = t;
                next[f] = -1;
                if (tail[v] < 0)
                    head[v] = f;
                else
                    next[tail[v]] = f;
                tail[v] = f;
            }
        }
        const int64_t u = node[e]; /* and frees its server here */
        if (head[u] >= 0) {
            const int64_t f = head[u];
            head[u] = next[f];
            if (head[u] < 0)
                tail[u] = -1;
            wait[f] = t - asked[f];
            Event in = {t + dur[f], (int32_t)made++, (int32_t)f};
            push(heap, &size, in);
        } else {
            free_[u]++;
        }
    }
    Py_END_ALLOW_THREADS
    PyMem_RawFree(heap), PyMem_RawFree(free_), PyMem_RawFree(head), PyMem_RawFree(tail);
    PyMem_RawFree(next), PyMem_RawFree(last), PyMem_RawFree(asked);
    Py_RETURN_NONE;
}

static PyMethodDef methods[] = {
    {"leave", leave, METH_VARARGS,
     "leave(n, robots, floors, node, start, dur, first, servers, out, wait): the network of "
     "queues' leave time and wait of every stay (addresses of contiguous buffers; see "
     "network.c)."},
    {NULL, NULL, 0, NULL}};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "network",
                                    "The floor as a network of queues (see network.c).", -1,
                                    methods};

PyMODINIT_FUNC PyInit_network(void) { return PyModule_Create(&module); }
