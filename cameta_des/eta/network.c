/* The floor as a network of first-come-first-served queues (queueing.py's network_leave,
 * which this is, event for event: the same events in the same order, so the same times;
 * tested equal). The planner's predictor runs it for every candidate route (graph.py's
 * eta_networks): for a 1000-robot fleet (18,769 stays) about 22 ms a network compiled by
 * mypyc, 2.5-3.5 ms here (measured beside a training run on the same two cores); the three
 * networks of the standard 1000-robot fleet (22,187 stays) and their features 6.0 / 7.3 ms
 * with the pop below (comparisons without branches), against 7.8 / 8.7 ms with a sift-down
 * that branches (two runs, alternating, the machine otherwise idle; the hole sent down to a
 * leaf alone, with branches, made no difference).
 *
 * Stay e is robot r's visit of floor node node[e] (robot r's stays are first[r] ..
 * first[r + 1] - 1, along its route); once in, it lasts dur[e]. Every robot stands in its
 * first node from the start (its stay there ends at start[r] + dur[first[r]]). A stay that
 * ends asks for the robot's next node (in at once if one of its servers[v] servers is free,
 * else queued there), and frees its own node's server: the first stay queued there goes in.
 * Events (a stay ends) are taken by time, ties in the order they were made. Writes each
 * stay's features: log(1 + its delay when it leaves) / 5, against its naive leave time, and
 * log(1 + its wait to enter) / 5 (graph.py's eta_network's columns). A network is a row of
 * 13 int64 (``leave_many``'s spec): its stays, robots and floor nodes; the raw addresses of
 * contiguous arrays node, start, dur, first, servers, naive and feats (node, first and
 * servers int64, feats float32 (stays, width), the others float64); then width, the column
 * of the delay and that of the wait (-1: none). */

#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <stdint.h>

#if defined(__unix__) || defined(__APPLE__)
#include <pthread.h>
#define HAVE_THREADS 1
#endif

typedef struct {
    double t;
    int32_t made, stay; /* (a fleet's stays and events fit in 32 bits) */
} Event;

/* Whether event a comes before b: by time, then by the order made. Without branches (a
 * heap's comparisons go either way as often: with branches, the pop's comparisons and jumps
 * took a third of the simulation's samples, perf annotate); a slot past the heap's end
 * holds an event after every other (END). */
static inline int before(const Event *a, const Event *b) {
    return (a->t < b->t) | ((a->t == b->t) & (a->made < b->made));
}

static const Event END = {INFINITY, INT32_MAX, -1};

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

/* The first event out. The hole it leaves goes down to a leaf along the earlier child, and
 * the last event rises into it from there (it was a leaf, and most often stays one). The
 * events' order is strict (no two are made at once), so any heap gives them back in the
 * same order. The heap has room for one more than it holds (END, past its end). */
static inline Event pop(Event *heap, int64_t *n) {
    const Event top = heap[0];
    const int64_t size = --(*n);
    const Event last = heap[size];
    heap[size] = END;
    int64_t i = 0, c;
    while ((c = 2 * i + 1) < size) {
        c += before(&heap[c + 1], &heap[c]);
        heap[i] = heap[c];
        i = c;
    }
    while (i > 0) {
        const int64_t up = (i - 1) / 2;
        if (!before(&last, &heap[up]))
            break;
        heap[i] = heap[up];
        i = up;
    }
    if (size > 0)
        heap[i] = last;
    return top;
}

/* One network: its stays, robots and floor nodes, its inputs, and where its features go. */
typedef struct {
    int64_t n, robots, floors;
    const int64_t *node, *first, *servers;
    const double *start, *dur, *naive;
    float *feats;
    int64_t width, col, wait_col;
} Net;

/* log(1 + x) / 5 of x >= 0 (0 for 0: no call), as graph.py's numpy computes it. */
static inline float scaled(double x) { return x > 0.0 ? (float)(log1p(x) / 5.0) : 0.0f; }

/* Simulates one network and writes its features (no Python: called without the lock); 0,
 * or -1 out of memory. */
static int simulate(const Net *N) {
    const int64_t n = N->n, robots = N->robots, floors = N->floors;
    const int64_t *node = N->node, *first = N->first, *servers = N->servers;
    const double *start = N->start, *dur = N->dur;
    size_t ns = (size_t)(n > 0 ? n : 1), nf = (size_t)(floors > 0 ? floors : 1);
    double *out = PyMem_RawMalloc(sizeof(double) * ns); /* each stay's leave time */
    double *wait = PyMem_RawMalloc(sizeof(double) * ns);
    Event *heap = PyMem_RawMalloc(sizeof(Event) * (ns + 1));
    int64_t *free_ = PyMem_RawMalloc(sizeof(int64_t) * nf);
    int64_t *head = PyMem_RawMalloc(sizeof(int64_t) * nf); /* each node's queue: a list */
    int64_t *tail = PyMem_RawMalloc(sizeof(int64_t) * nf);
    int64_t *next = PyMem_RawMalloc(sizeof(int64_t) * ns);
    int64_t *last = PyMem_RawMalloc(sizeof(int64_t) * ns); /* its robot's last stay */
    double *asked = PyMem_RawMalloc(sizeof(double) * ns);
    int ok = out && wait && heap && free_ && head && tail && next && last && asked;
    if (ok) {
        int64_t size = 0, made = 0;
        for (int64_t v = 0; v < floors; v++) {
            free_[v] = servers[v];
            head[v] = tail[v] = -1;
        }
        for (int64_t e = 0; e < n; e++)
            out[e] = wait[e] = 0.0;
        /* the first stays, in robot order (a heap built of them in that order pops as
         * Python's heapify of the same list does: by time, then order made) */
        for (int64_t r = 0; r < robots; r++) {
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
        /* the features: the delay against the naive leave time, and the wait */
        float *f = N->feats;
        const int64_t w = N->width, c = N->col, cw = N->wait_col;
        for (int64_t e = 0; e < n; e++) {
            f[e * w + c] = scaled(out[e] - N->naive[e]);
            if (cw >= 0)
                f[e * w + cw] = scaled(wait[e]);
        }
    }
    PyMem_RawFree(out), PyMem_RawFree(wait);
    PyMem_RawFree(heap), PyMem_RawFree(free_), PyMem_RawFree(head), PyMem_RawFree(tail);
    PyMem_RawFree(next), PyMem_RawFree(last), PyMem_RawFree(asked);
    return ok ? 0 : -1;
}

#define AT(x, type) ((type)(uintptr_t)(x))

/* ``leave_many``: the networks are taken by ``threads`` threads, each the next one not yet
 * taken (the planner's predictor simulates one to three a candidate route, every candidate
 * at once). */
typedef struct {
    const Net *nets;
    int64_t m;
    int64_t taken; /* (atomic) */
    int failed;    /* (atomic) */
} Pool;

static void *work(void *arg) {
    Pool *P = arg;
    for (;;) {
        int64_t i = __atomic_fetch_add(&P->taken, 1, __ATOMIC_RELAXED);
        if (i >= P->m)
            break;
        if (simulate(&P->nets[i]) < 0)
            __atomic_store_n(&P->failed, 1, __ATOMIC_RELAXED);
    }
    return NULL;
}

#define MAX_THREADS 64
#define SPEC 13 /* int64 a network in leave_many's spec */

static PyObject *leave_many(PyObject *self, PyObject *args) {
    Py_ssize_t m, threads;
    unsigned long long at;
    if (!PyArg_ParseTuple(args, "nnK", &m, &threads, &at))
        return NULL;
    const int64_t *spec = AT(at, const int64_t *); /* m rows of SPEC (see the top) */
    Net *nets = PyMem_RawMalloc(sizeof(Net) * (size_t)(m > 0 ? m : 1));
    if (!nets)
        return PyErr_NoMemory();
    for (Py_ssize_t i = 0; i < m; i++) {
        const int64_t *r = spec + SPEC * i;
        if (r[0] >= INT32_MAX / 4) {
            PyMem_RawFree(nets);
            PyErr_SetString(PyExc_ValueError, "too many stays for the network of queues");
            return NULL;
        }
        nets[i] = (Net){r[0], r[1], r[2], AT(r[3], const int64_t *), AT(r[6], const int64_t *),
                        AT(r[7], const int64_t *), AT(r[4], const double *),
                        AT(r[5], const double *), AT(r[8], const double *), AT(r[9], float *),
                        r[10], r[11], r[12]};
    }
    Pool P = {nets, m, 0, 0};
    threads = threads < 1 ? 1 : threads > MAX_THREADS ? MAX_THREADS : threads;
    if (threads > m)
        threads = m > 0 ? m : 1;
    Py_BEGIN_ALLOW_THREADS
#ifdef HAVE_THREADS
    pthread_t ids[MAX_THREADS];
    int started[MAX_THREADS] = {0};
    for (Py_ssize_t t = 1; t < threads; t++)
        started[t] = pthread_create(&ids[t], NULL, work, &P) == 0;
    work(&P); /* (a thread that did not start leaves its networks to the others) */
    for (Py_ssize_t t = 1; t < threads; t++)
        if (started[t])
            pthread_join(ids[t], NULL);
#else
    work(&P);
#endif
    Py_END_ALLOW_THREADS
    PyMem_RawFree(nets);
    if (P.failed)
        return PyErr_NoMemory();
    Py_RETURN_NONE;
}

#undef AT

static PyMethodDef methods[] = {
    {"leave_many", leave_many, METH_VARARGS,
     "leave_many(m, threads, spec): the network of queues' delay and wait of every stay of "
     "m networks, as features, on up to ``threads`` threads at once; spec: the address of an "
     "(m, 13) int64 array, a row a network (see network.c)."},
    {NULL, NULL, 0, NULL}};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "network",
                                    "The floor as a network of queues (see network.c).", -1,
                                    methods};

PyMODINIT_FUNC PyInit_network(void) { return PyModule_Create(&module); }
