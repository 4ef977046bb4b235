/* The floor as a network of first-come-first-served queues (queueing.py's network_leave,
 * which this is, event for event: the same events in the same order, so the same times;
 * tested equal). The planner's predictor runs it for every candidate route (graph.py's
 * eta_networks), so it is here in C, several times faster than the Python compiled by mypyc;
 * the heap's pop below compares without branches, which is faster than a sift-down that
 * branches.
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
 * of the delay and that of the wait (-1: none).
 *
 * Below it, the floor replayed by the engine's rules (``replay_many``). */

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

/* The floor replayed by the engine's rules (queueing.py's replay_leave, which this is, event
 * for event: tested equal): a robot waiting for its next node holds the one it is in, the
 * waiting go in by key (robot key[r], then robot), a wait that closes a wait-for cycle found
 * by the engine's bounded breadth-first search rotates it, and a robot that waits
 * ``patience`` seconds otherwise is pushed through over its next node's capacity. A robot
 * leaves the floor when its last stay ends. Writes log(1 + delay) / 5 and log(1 + wait) / 5
 * into columns col and col + 1 of feats (a stay never left: no delay). A replay is a row of
 * 13 int64 (``replay_many``'s spec): stays, robots, floor nodes; the addresses of node,
 * start, dur, first, servers, key (per robot), naive, feats (node, first, servers int64,
 * feats float32, the others float64); then width and col; patience is the call's. */
typedef struct {
    int64_t n, robots, floors;
    const int64_t *node, *first, *servers;
    const double *start, *dur, *key, *naive;
    float *feats;
    int64_t width, col;
    double patience;
} Replay;

#define PUSHED (1 << 30) /* an event's stay with this bit: its patience is over */
#define CYCLE_LEN 4      /* the engine's bounds (localplanner._cycle_from) */
#define CYCLE_SEEN 24

typedef struct {
    const int64_t *node;
    const double *dur, *key;
    const int64_t *robot_of;
    double *leave, *wait, *asked;
    int64_t *wants, *wnext, *wprev, *whead, *qnext, *qhead, *free_;
    Event *heap;
    int64_t size, made;
} RState;

static void r_push(RState *S, double t, int64_t stay) {
    Event ev = {t, (int32_t)S->made++, (int32_t)stay};
    push(S->heap, &S->size, ev);
}

/* Each node's waiting holders (robots in it waiting for their next node): a list. */
static void add_waiting(RState *S, int64_t v, int64_t e) {
    S->wprev[e] = -1;
    S->wnext[e] = S->whead[v];
    if (S->whead[v] >= 0)
        S->wprev[S->whead[v]] = e;
    S->whead[v] = e;
}

static void drop_waiting(RState *S, int64_t v, int64_t e) {
    if (S->wprev[e] >= 0)
        S->wnext[S->wprev[e]] = S->wnext[e];
    else
        S->whead[v] = S->wnext[e];
    if (S->wnext[e] >= 0)
        S->wprev[S->wnext[e]] = S->wprev[e];
}

static void move(RState *S, int64_t e, double t) { /* e's robot into its next node at t */
    const int64_t f = e + 1;
    S->leave[e] = t;
    S->wait[f] = t - S->asked[e];
    if (S->wants[e] >= 0)
        drop_waiting(S, S->node[e], e);
    S->wants[e] = -1;
    r_push(S, t + S->dur[f], f);
}

/* A robot left node u at t: its slot to the first valid waiter by (key, robot), in turn. */
static void r_release(RState *S, int64_t u, double t) {
    for (;;) {
        if (S->free_[u] < 0) {
            S->free_[u]++;
            return;
        }
        int64_t best = -1, *link = &S->qhead[u], *best_link = NULL;
        while (*link >= 0) { /* (stale entries, moved on by a rotation or a push, go) */
            const int64_t x = *link;
            if (S->wants[x] != u) {
                *link = S->qnext[x];
                continue;
            }
            if (best < 0) {
                best = x, best_link = link;
            } else {
                const double kx = S->key[S->robot_of[x]], kb = S->key[S->robot_of[best]];
                if (kx < kb || (kx == kb && S->robot_of[x] < S->robot_of[best]))
                    best = x, best_link = link;
            }
            link = &S->qnext[x];
        }
        if (best < 0) {
            S->free_[u]++;
            return;
        }
        *best_link = S->qnext[best];
        move(S, best, t);
        u = S->node[best];
    }
}

static void sort_small(int64_t *a, int64_t m) { /* (a node's few holders: insertion) */
    for (int64_t i = 1; i < m; i++) {
        const int64_t x = a[i];
        int64_t j = i;
        for (; j > 0 && a[j - 1] > x; j--)
            a[j] = a[j - 1];
        a[j] = x;
    }
}

/* The shortest wait-for cycle closed by e's wait (queueing.py's _replay_cycle): its stays
 * into cycle, e first; returns its length (0: none). stamp/parent: scratch per stay. */
static int64_t find_cycle(RState *S, int64_t e, const int64_t *servers, int64_t *stamp,
                          int64_t *parent, int64_t search, int64_t *cycle, int64_t *buf,
                          int64_t *front, int64_t *nxt) {
    const int64_t home = S->node[e];
    int64_t nfront = 1, nnxt, seen = 1, ends = 0;
    /* a cycle ends with a robot q waiting for e's node, and somebody waiting for q's (the
     * engine's test too: most waits close no cycle) */
    for (int64_t q = S->qhead[home]; q >= 0 && !ends; q = S->qnext[q])
        if (S->wants[q] == home)
            for (int64_t r = S->qhead[S->node[q]]; r >= 0 && !ends; r = S->qnext[r])
                ends = S->wants[r] == S->node[q];
    if (!ends)
        return 0;
    front[0] = e;
    stamp[e] = search, parent[e] = e;
    for (int level = 0; level < CYCLE_LEN; level++) {
        nnxt = 0;
        for (int64_t i = 0; i < nfront; i++) {
            const int64_t r = front[i];
            if (r != e && S->wants[r] == home) {
                int64_t k = 0, x = r;
                cycle[k++] = x;
                while (x != e) {
                    x = parent[x];
                    cycle[k++] = x;
                }
                for (int64_t a = 0, b = k - 1; a < b; a++, b--) {
                    const int64_t tmp = cycle[a];
                    cycle[a] = cycle[b], cycle[b] = tmp;
                }
                if (k > 2 || (servers[home] >= 2 && servers[S->wants[e]] >= 2))
                    return k;
            }
            int64_t m = 0; /* the waiting holders of the node r wants, in order */
            for (int64_t h = S->whead[S->wants[r]]; h >= 0; h = S->wnext[h])
                buf[m++] = h;
            sort_small(buf, m);
            for (int64_t j = 0; j < m; j++) {
                const int64_t h = buf[j];
                if (stamp[h] != search) {
                    stamp[h] = search, parent[h] = r, seen++;
                    nxt[nnxt++] = h;
                }
            }
        }
        if (nnxt == 0 || seen > CYCLE_SEEN)
            break;
        for (int64_t i = 0; i < nnxt; i++)
            front[i] = nxt[i];
        nfront = nnxt;
    }
    return 0;
}

static int replay(const Replay *P) {
    const int64_t n = P->n, robots = P->robots, floors = P->floors;
    size_t ns = (size_t)(n > 0 ? n : 1), nf = (size_t)(floors > 0 ? floors : 1);
    RState S = {P->node, P->dur, P->key, NULL, NULL, NULL, NULL, NULL, NULL, NULL, NULL,
                NULL, NULL, NULL, NULL, 0, 0};
    int64_t *robot_of = PyMem_RawMalloc(sizeof(int64_t) * ns);
    int64_t *last = PyMem_RawMalloc(sizeof(int64_t) * ns);
    int64_t *stamp = PyMem_RawMalloc(sizeof(int64_t) * ns);
    int64_t *parent = PyMem_RawMalloc(sizeof(int64_t) * ns);
    int64_t *buf = PyMem_RawMalloc(sizeof(int64_t) * ns); /* a node's holders */
    int64_t *front = PyMem_RawMalloc(sizeof(int64_t) * ns); /* the search's frontiers */
    int64_t *nxt = PyMem_RawMalloc(sizeof(int64_t) * ns);
    S.leave = PyMem_RawMalloc(sizeof(double) * ns);
    S.wait = PyMem_RawMalloc(sizeof(double) * ns);
    S.asked = PyMem_RawMalloc(sizeof(double) * ns);
    S.wants = PyMem_RawMalloc(sizeof(int64_t) * ns);
    S.wnext = PyMem_RawMalloc(sizeof(int64_t) * ns);
    S.wprev = PyMem_RawMalloc(sizeof(int64_t) * ns);
    S.qnext = PyMem_RawMalloc(sizeof(int64_t) * ns);
    S.whead = PyMem_RawMalloc(sizeof(int64_t) * nf);
    S.qhead = PyMem_RawMalloc(sizeof(int64_t) * nf);
    S.free_ = PyMem_RawMalloc(sizeof(int64_t) * nf);
    S.heap = PyMem_RawMalloc(sizeof(Event) * (2 * ns + 1)); /* a stay's end, its patience */
    S.robot_of = robot_of;
    int ok = robot_of && last && stamp && parent && buf && front && nxt && S.leave && S.wait && S.asked &&
             S.wants && S.wnext && S.wprev && S.qnext && S.whead && S.qhead && S.free_ && S.heap;
    if (ok) {
        const int64_t *node = P->node, *first = P->first, *servers = P->servers;
        int64_t cycle[CYCLE_LEN + 1], search = 0;
        for (int64_t v = 0; v < floors; v++) {
            S.free_[v] = servers[v];
            S.whead[v] = S.qhead[v] = -1;
        }
        for (int64_t e = 0; e < n; e++) {
            S.leave[e] = NAN, S.wait[e] = 0.0, S.asked[e] = 0.0;
            S.wants[e] = -1, stamp[e] = -1;
        }
        for (int64_t r = 0; r < robots; r++) {
            const int64_t lo = first[r], hi = first[r + 1];
            for (int64_t e = lo; e < hi; e++)
                last[e] = hi - 1, robot_of[e] = r;
            if (lo == hi)
                continue;
            S.free_[node[lo]]--;
            r_push(&S, P->start[r] + P->dur[lo], lo);
        }
        while (S.size > 0) {
            const Event ev = pop(S.heap, &S.size);
            const double t = ev.t;
            if (ev.stay & PUSHED) { /* patience over: pushed through if it still waits */
                const int64_t e = ev.stay & ~PUSHED;
                if (S.wants[e] >= 0) {
                    S.free_[S.wants[e]]--;
                    move(&S, e, t);
                    r_release(&S, node[e], t);
                }
                continue;
            }
            const int64_t e = ev.stay, u = node[e];
            if (e == last[e]) { /* arrived: off the floor */
                S.leave[e] = t;
                r_release(&S, u, t);
                continue;
            }
            const int64_t v = node[e + 1];
            S.asked[e] = t;
            if (S.free_[v] > 0) {
                S.free_[v]--;
                move(&S, e, t);
                r_release(&S, u, t);
                continue;
            }
            S.wants[e] = v;
            add_waiting(&S, u, e);
            S.qnext[e] = S.qhead[v]; /* (the order of the list does not matter) */
            S.qhead[v] = e;
            const int64_t k = find_cycle(&S, e, servers, stamp, parent, search++, cycle, buf,
                                         front, nxt);
            if (k > 0) {
                for (int64_t i = 0; i < k; i++)
                    move(&S, cycle[i], t);
            } else {
                Event ev2 = {t + P->patience, (int32_t)S.made++, (int32_t)(e | PUSHED)};
                push(S.heap, &S.size, ev2);
            }
        }
        float *f = P->feats;
        const int64_t w = P->width, c = P->col;
        for (int64_t e = 0; e < n; e++) {
            const double late = S.leave[e] - P->naive[e]; /* (NaN: never left, no delay) */
            f[e * w + c] = late > 0.0 ? scaled(late) : 0.0f;
            f[e * w + c + 1] = scaled(S.wait[e]);
        }
    }
    PyMem_RawFree(robot_of), PyMem_RawFree(last), PyMem_RawFree(stamp);
    PyMem_RawFree(parent), PyMem_RawFree(buf), PyMem_RawFree(front), PyMem_RawFree(nxt);
    PyMem_RawFree(S.leave);
    PyMem_RawFree(S.wait), PyMem_RawFree(S.asked), PyMem_RawFree(S.wants);
    PyMem_RawFree(S.wnext), PyMem_RawFree(S.wprev), PyMem_RawFree(S.qnext);
    PyMem_RawFree(S.whead), PyMem_RawFree(S.qhead), PyMem_RawFree(S.free_);
    PyMem_RawFree(S.heap);
    return ok ? 0 : -1;
}

#define AT(x, type) ((type)(uintptr_t)(x))

/* ``leave_many``: the networks are taken by ``threads`` threads, each the next one not yet
 * taken (the planner's predictor simulates one to three a candidate route, every candidate
 * at once). */
typedef struct {
    const Net *nets;       /* the networks, or */
    const Replay *replays; /* the replays */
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
        if ((P->nets ? simulate(&P->nets[i]) : replay(&P->replays[i])) < 0)
            __atomic_store_n(&P->failed, 1, __ATOMIC_RELAXED);
    }
    return NULL;
}

#define MAX_THREADS 64

/* Runs the pool's jobs on up to ``threads`` threads, without Python's lock; 0 or -1. */
static int run_pool(Pool *P, Py_ssize_t threads) {
    threads = threads < 1 ? 1 : threads > MAX_THREADS ? MAX_THREADS : threads;
    if (threads > P->m)
        threads = P->m > 0 ? P->m : 1;
    Py_BEGIN_ALLOW_THREADS
#ifdef HAVE_THREADS
    pthread_t ids[MAX_THREADS];
    int started[MAX_THREADS] = {0};
    for (Py_ssize_t t = 1; t < threads; t++)
        started[t] = pthread_create(&ids[t], NULL, work, P) == 0;
    work(P); /* (a thread that did not start leaves its jobs to the others) */
    for (Py_ssize_t t = 1; t < threads; t++)
        if (started[t])
            pthread_join(ids[t], NULL);
#else
    work(P);
#endif
    Py_END_ALLOW_THREADS
    return P->failed ? -1 : 0;
}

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
    Pool P = {nets, NULL, m, 0, 0};
    const int failed = run_pool(&P, threads);
    PyMem_RawFree(nets);
    if (failed)
        return PyErr_NoMemory();
    Py_RETURN_NONE;
}

#define REPLAY_SPEC 13 /* int64 a replay in replay_many's spec */

static PyObject *replay_many(PyObject *self, PyObject *args) {
    Py_ssize_t m, threads;
    unsigned long long at;
    double patience;
    if (!PyArg_ParseTuple(args, "nnKd", &m, &threads, &at, &patience))
        return NULL;
    const int64_t *spec = AT(at, const int64_t *); /* m rows of REPLAY_SPEC (see replay) */
    Replay *reps = PyMem_RawMalloc(sizeof(Replay) * (size_t)(m > 0 ? m : 1));
    if (!reps)
        return PyErr_NoMemory();
    for (Py_ssize_t i = 0; i < m; i++) {
        const int64_t *r = spec + REPLAY_SPEC * i;
        if (r[0] >= PUSHED) {
            PyMem_RawFree(reps);
            PyErr_SetString(PyExc_ValueError, "too many stays for the replay");
            return NULL;
        }
        reps[i] = (Replay){r[0], r[1], r[2], AT(r[3], const int64_t *), AT(r[6], const int64_t *),
                           AT(r[7], const int64_t *), AT(r[4], const double *),
                           AT(r[5], const double *), AT(r[8], const double *),
                           AT(r[9], const double *), AT(r[10], float *), r[11], r[12], patience};
    }
    Pool P = {NULL, reps, m, 0, 0};
    const int failed = run_pool(&P, threads);
    PyMem_RawFree(reps);
    if (failed)
        return PyErr_NoMemory();
    Py_RETURN_NONE;
}

#undef AT

static PyMethodDef methods[] = {
    {"leave_many", leave_many, METH_VARARGS,
     "leave_many(m, threads, spec): the network of queues' delay and wait of every stay of "
     "m networks, as features, on up to ``threads`` threads at once; spec: the address of an "
     "(m, 13) int64 array, a row a network (see network.c)."},
    {"replay_many", replay_many, METH_VARARGS,
     "replay_many(m, threads, spec, patience): the floor replayed by the engine's rules, the "
     "delay and wait of every stay of m fleets, as features, on up to ``threads`` threads; "
     "spec: the address of an (m, 13) int64 array, a row a fleet (see network.c)."},
    {NULL, NULL, 0, NULL}};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "network",
                                    "The floor as a network of queues (see network.c).", -1,
                                    methods};

PyMODINIT_FUNC PyInit_network(void) { return PyModule_Create(&module); }
