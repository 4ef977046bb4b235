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
#include <string.h>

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

static void sort_small(int64_t *a, int64_t m) { /* (a few ids: insertion) */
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

/* ---- The floor replayed with the local planner's ways round (eta/detour.py's DetourReplay
 * and detour_leave, which this is, event for event: tested equal): the replay above at one
 * robot a cell, and also the one-way rule for one-robot corridors (corridors.py), the detour
 * round a corridor a robot is kept out of (no longer than its route left plus the corridor's
 * length), and a knot's way out: its robot of the lowest priority that can step off the
 * knot's nodes goes round them by a shortest path. A robot's route is replaced by a way
 * round; each stay of its first route is matched to its next visit of that node, a stay
 * gone round leaves when the next matched one does. Writes log(1 + delay) / 5 and log(1 +
 * wait) / 5 into columns 0 and 1 of feats (width 2). A replay is a row of 13 int64
 * (``detour_many``'s spec): stays, robots, floor nodes; the addresses of node, start, dur,
 * first, servers, key, naive, feats, and of the floor's neighbour lists (nb_first: floors +
 * 1 offsets into nb); the call gives a way round's step and the patience. */
typedef struct {
    int64_t n, robots, floors;
    const int64_t *node, *first, *servers, *nb_first, *nb;
    const double *start, *dur, *key, *naive;
    float *feats;
    double step_s, patience;
} Detour;

typedef struct { /* a growing list of int64 (a set where said) */
    int64_t *a;
    int64_t n, cap;
} List;

static int l_push(List *l, int64_t x) {
    if (l->n == l->cap) {
        int64_t cap = l->cap ? 2 * l->cap : 4;
        int64_t *a = PyMem_RawRealloc(l->a, sizeof(int64_t) * (size_t)cap);
        if (!a)
            return -1;
        l->a = a, l->cap = cap;
    }
    l->a[l->n++] = x;
    return 0;
}

static int64_t l_find(const List *l, int64_t x) {
    for (int64_t i = 0; i < l->n; i++)
        if (l->a[i] == x)
            return i;
    return -1;
}

static int s_add(List *l, int64_t x) { return l_find(l, x) >= 0 ? 0 : l_push(l, x); }

static void s_discard(List *l, int64_t x) { /* (a set's order is never read: sorted first) */
    int64_t i = l_find(l, x);
    if (i >= 0)
        l->a[i] = l->a[--l->n];
}

#define NO (-1)
#define KNOT_ROBOTS 16
#define KNOT_TRIES 8
#define ADAPT_PER_INSTANT 2
#define DEPTH 2
#define EVENTS_PER_STAY 64 /* events a replay makes at most, per stay (and one more) */

typedef struct {
    const Detour *P;
    /* the corridors: each node's (NO: none), each corridor's chain (offsets into chain),
     * the outside neighbour of side 0 of a one-node chain; who is inside from each side
     * (counts), who waits at each side (sets), the side closed for now (NO: none) */
    int64_t *of, *chain_first, *chain, *side0, *inside, *closed, ncorr;
    List *cwait, *ruled;
    int64_t *way_c, *way_k; /* robot -> the corridor it counts in, and from which side */
    /* robots: the route (its first one inside node, or its own way round), where on it, its
     * goal, the node it waits for, whether done, when it asked */
    int64_t **route, *rlen, *pos, *goal, *want, *done, *taken, *lo;
    double *asked, *adapt_t;
    int64_t *adapt_n;
    int64_t *free_, *onode, *ohead, *onext, *oprev; /* who stands in each node: a list */
    List *qkey; /* each node's waiting robots: a heap by (key, robot) */
    List *wnode, *wleave_bits, *wwait_bits; /* each robot's way: node, leave, wait */
    Event *heap;
    int64_t size, made, hcap;
    /* the searches' scratch */
    int64_t *prev, *depth, *vstamp, *fstamp, *queue, *kstamp, *stack, *seen, *path;
    int64_t vgen, fgen, kgen;
    int failed;
} DState;

static inline double bits_d(int64_t b) { double d; memcpy(&d, &b, sizeof d); return d; }
static inline int64_t d_bits(double d) { int64_t b; memcpy(&b, &d, sizeof b); return b; }

static void d_at(DState *S, double t, int64_t kind, int64_t r) {
    if (S->size + 1 >= S->hcap) {
        int64_t cap = 2 * S->hcap;
        Event *h = PyMem_RawRealloc(S->heap, sizeof(Event) * (size_t)cap);
        if (!h) {
            S->failed = 1;
            return;
        }
        for (int64_t i = S->hcap; i < cap; i++)
            h[i] = END;
        S->heap = h, S->hcap = cap;
    }
    Event ev = {t, (int32_t)S->made++, (int32_t)(2 * r + kind)};
    push(S->heap, &S->size, ev);
}

/* -- the corridors (corridors.py's Corridors) */
static int64_t c_side(DState *S, int64_t c, int64_t frm, int64_t to) {
    const int64_t a = S->chain_first[c], b = S->chain_first[c + 1];
    if (b - a > 1)
        return to == S->chain[a] ? 0 : 1;
    return frm == S->side0[c] ? 0 : 1;
}

static int c_blocked(DState *S, int64_t r, int64_t frm, int64_t to) {
    const int64_t c = S->of[to];
    if (c == NO || S->of[frm] == c || S->way_c[r] == c)
        return 0;
    const int64_t k = c_side(S, c, frm, to);
    return S->inside[2 * c + 1 - k] > 0 || S->closed[c] == k;
}

static void c_wait(DState *S, int64_t r, int64_t frm, int64_t to) {
    const int64_t c = S->of[to];
    if (c != NO && S->of[frm] != c && s_add(&S->cwait[2 * c + c_side(S, c, frm, to)], r) < 0)
        S->failed = 1;
}

static void c_unwait(DState *S, int64_t r, int64_t frm, int64_t to) {
    const int64_t c = S->of[to];
    if (c != NO && S->of[frm] != c)
        s_discard(&S->cwait[2 * c + c_side(S, c, frm, to)], r);
}

static int64_t c_leave(DState *S, int64_t r) {
    const int64_t c = S->way_c[r];
    if (c == NO)
        return NO;
    const int64_t k = S->way_k[r];
    S->way_c[r] = NO;
    if (--S->inside[2 * c + k] == 0 && S->closed[c] == k)
        S->closed[c] = NO;
    return c;
}

static void c_enter(DState *S, int64_t r, int64_t frm, int64_t to) {
    const int64_t c = S->of[to];
    if (c == NO || S->of[frm] == c || S->way_c[r] == c)
        return;
    c_leave(S, r);
    const int64_t k = c_side(S, c, frm, to);
    S->inside[2 * c + k]++;
    s_discard(&S->cwait[2 * c + k], r);
    S->way_c[r] = c, S->way_k[r] = k;
    if (S->cwait[2 * c + 1 - k].n > 0)
        S->closed[c] = k;
}

static int64_t c_moved(DState *S, int64_t r, int64_t frm, int64_t to) {
    const int64_t cf = frm >= 0 ? S->of[frm] : NO, ct = S->of[to];
    if (cf == ct)
        return NO;
    int64_t left = NO;
    if (cf != NO)
        left = c_leave(S, r);
    if (ct != NO)
        c_enter(S, r, frm, to);
    return left;
}

/* -- the replay */
static inline double d_dur(DState *S, int64_t r, int64_t p) {
    return S->taken[r] ? (p == 0 ? 0.0 : S->P->step_s) : S->P->dur[S->lo[r] + p];
}

static void q_push(DState *S, int64_t v, int64_t r) { /* (key, robot) into node v's heap */
    List *q = &S->qkey[v];
    if (l_push(q, r) < 0) {
        S->failed = 1;
        return;
    }
    const double *key = S->P->key;
    int64_t i = q->n - 1;
    while (i > 0) {
        int64_t up = (i - 1) / 2, x = q->a[up];
        if (key[x] < key[r] || (key[x] == key[r] && x < r))
            break;
        q->a[i] = x;
        i = up;
    }
    q->a[i] = r;
}

static int64_t q_pop(DState *S, int64_t v) {
    List *q = &S->qkey[v];
    const double *key = S->P->key;
    const int64_t top = q->a[0], last = q->a[--q->n];
    int64_t i = 0, m = q->n;
    for (;;) {
        int64_t c = 2 * i + 1;
        if (c >= m)
            break;
        if (c + 1 < m && (key[q->a[c + 1]] < key[q->a[c]]
                          || (key[q->a[c + 1]] == key[q->a[c]] && q->a[c + 1] < q->a[c])))
            c++;
        const int64_t x = q->a[c];
        if (key[last] < key[x] || (key[last] == key[x] && last < x))
            break;
        q->a[i] = x;
        i = c;
    }
    if (m > 0)
        q->a[i] = last;
    return top;
}

static void o_set(DState *S, int64_t r, int64_t v) { /* r now stands in v (NO: nowhere) */
    const int64_t u = S->onode[r];
    if (u >= 0) {
        if (S->oprev[r] >= 0)
            S->onext[S->oprev[r]] = S->onext[r];
        else
            S->ohead[u] = S->onext[r];
        if (S->onext[r] >= 0)
            S->oprev[S->onext[r]] = S->oprev[r];
    }
    S->onode[r] = v;
    if (v >= 0) {
        S->oprev[r] = NO;
        S->onext[r] = S->ohead[v];
        if (S->ohead[v] >= 0)
            S->oprev[S->ohead[v]] = r;
        S->ohead[v] = r;
    }
}

static void way_add(DState *S, int64_t r, int64_t v, double wait) {
    if (l_push(&S->wnode[r], v) < 0 || l_push(&S->wleave_bits[r], d_bits(NAN)) < 0
        || l_push(&S->wwait_bits[r], d_bits(wait)) < 0)
        S->failed = 1;
}

static void d_go(DState *S, int64_t r, double t, int64_t depth);
static void d_release(DState *S, int64_t u, double t);
static void d_wake(DState *S, int64_t c, double t);

static void d_move(DState *S, int64_t r, double t) {
    const int64_t u = S->route[r][S->pos[r]], v = S->route[r][S->pos[r] + 1];
    S->free_[v]--;
    o_set(S, r, v);
    const int64_t left = c_moved(S, r, u, v);
    S->pos[r]++;
    S->want[r] = NO;
    S->wleave_bits[r].a[S->wleave_bits[r].n - 1] = d_bits(t);
    way_add(S, r, v, t - S->asked[r]);
    d_at(S, t + d_dur(S, r, S->pos[r]), 0, r);
    d_release(S, u, t);
    if (left != NO)
        d_wake(S, left, t);
}

static void d_release(DState *S, int64_t u, double t) {
    S->free_[u]++;
    while (S->qkey[u].n > 0 && S->free_[u] > 0 && !S->failed) {
        const int64_t x = q_pop(S, u);
        if (S->want[x] != u || S->done[x])
            continue; /* (a stale entry) */
        const int64_t here = S->route[x][S->pos[x]];
        if (c_blocked(S, x, here, u)) {
            if (s_add(&S->ruled[S->of[u]], x) < 0)
                S->failed = 1;
            c_wait(S, x, here, u);
            continue;
        }
        c_enter(S, x, here, u);
        d_move(S, x, t);
        return;
    }
}

static void d_wake(DState *S, int64_t c, double t) {
    List *ruled = &S->ruled[c];
    const int64_t m = ruled->n;
    if (m == 0)
        return;
    int64_t *xs = PyMem_RawMalloc(sizeof(int64_t) * (size_t)m); /* (sorted, as it was) */
    if (!xs) {
        S->failed = 1;
        return;
    }
    memcpy(xs, ruled->a, sizeof(int64_t) * (size_t)m);
    sort_small(xs, m);
    for (int64_t i = 0; i < m && !S->failed; i++) {
        const int64_t x = xs[i], v = S->want[x];
        const int64_t here = S->route[x][S->pos[x]];
        if (v >= 0 && S->of[v] == c && !c_blocked(S, x, here, v)) {
            s_discard(ruled, x);
            c_unwait(S, x, here, v);
            S->want[x] = NO;
            d_go(S, x, t, 0);
        }
    }
    PyMem_RawFree(xs);
}

static int d_may_adapt(DState *S, int64_t r, double t) {
    if (S->adapt_t[r] == t) {
        if (S->adapt_n[r] >= ADAPT_PER_INSTANT)
            return 0;
        S->adapt_n[r]++;
    } else {
        S->adapt_t[r] = t, S->adapt_n[r] = 1;
    }
    return 1;
}

/* A shortest path src -> goal off the nodes stamped forbidden (fstamp == fgen), of at most
 * limit steps, breadth-first in the neighbours' order, into S->path; its length (0: none). */
static int64_t d_path(DState *S, int64_t src, int64_t goal, int64_t limit) {
    if (S->fstamp[goal] == S->fgen)
        return 0;
    const int64_t *nf = S->P->nb_first, *nb = S->P->nb;
    const int64_t g = ++S->vgen;
    int64_t head = 0, tail = 0;
    S->vstamp[src] = g, S->prev[src] = NO, S->depth[src] = 0;
    S->queue[tail++] = src;
    while (head < tail) {
        const int64_t x = S->queue[head++];
        if (x == goal) {
            int64_t m = 0;
            for (int64_t y = x; y != NO; y = S->prev[y])
                S->path[m++] = y;
            for (int64_t i = 0; i < m / 2; i++) {
                int64_t tmp = S->path[i];
                S->path[i] = S->path[m - 1 - i], S->path[m - 1 - i] = tmp;
            }
            return m;
        }
        if (S->depth[x] >= limit)
            continue;
        for (int64_t j = nf[x]; j < nf[x + 1]; j++) {
            const int64_t y = nb[j];
            if (S->vstamp[y] != g && S->fstamp[y] != S->fgen) {
                S->vstamp[y] = g, S->prev[y] = x, S->depth[y] = S->depth[x] + 1;
                S->queue[tail++] = y;
            }
        }
    }
    return 0;
}

static void d_take(DState *S, int64_t r, int64_t m) { /* the way round in S->path */
    int64_t *route = PyMem_RawMalloc(sizeof(int64_t) * (size_t)m);
    if (!route) {
        S->failed = 1;
        return;
    }
    memcpy(route, S->path, sizeof(int64_t) * (size_t)m);
    if (S->taken[r])
        PyMem_RawFree(S->route[r]);
    S->route[r] = route, S->rlen[r] = m, S->pos[r] = 0, S->taken[r] = 1;
}

static int d_detour(DState *S, int64_t r, double t, int64_t c) {
    const int64_t u = S->route[r][S->pos[r]], left = S->rlen[r] - 1 - S->pos[r];
    const int64_t a = S->chain_first[c], b = S->chain_first[c + 1];
    ++S->fgen;
    for (int64_t i = a; i < b; i++)
        if (S->chain[i] != u)
            S->fstamp[S->chain[i]] = S->fgen;
    const int64_t m = d_path(S, u, S->goal[r], left + (b - a));
    if (m < 2 || !d_may_adapt(S, r, t))
        return 0;
    d_take(S, r, m);
    return !S->failed;
}

/* The knot from r (everyone it waits on waits too, KNOT_ROBOTS at most) into S->seen,
 * sorted; its size, or 0: none. */
static int64_t d_knot(DState *S, int64_t r) {
    const int64_t g = ++S->kgen;
    int64_t ns = 0, top = 0;
    S->kstamp[r] = g, S->seen[ns++] = r, S->stack[top++] = r;
    while (top > 0) {
        if (ns > KNOT_ROBOTS)
            return 0;
        const int64_t x = S->stack[--top], v = S->want[x];
        if (v < 0 || (S->of[v] != NO && l_find(&S->ruled[S->of[v]], x) >= 0))
            return 0; /* it moves, or waits on a corridor's turn: no deadlock */
        for (int64_t h = S->ohead[v]; h >= 0; h = S->onext[h])
            if (S->kstamp[h] != g) {
                S->kstamp[h] = g, S->seen[ns++] = h, S->stack[top++] = h;
            }
    }
    sort_small(S->seen, ns);
    return ns;
}

static int d_resolve(DState *S, int64_t r, double t, int64_t depth) {
    int64_t ns = d_knot(S, r);
    if (ns == 0 || depth >= DEPTH)
        return 0;
    int64_t order[KNOT_ROBOTS + 1], nodes[KNOT_ROBOTS + 1];
    const double *key = S->P->key;
    for (int64_t i = 0; i < ns; i++) {
        nodes[i] = S->route[S->seen[i]][S->pos[S->seen[i]]];
        order[i] = S->seen[i];
    }
    for (int64_t i = 1; i < ns; i++) { /* by priority, the lowest first (stable) */
        int64_t x = order[i], j = i - 1;
        for (; j >= 0 && -key[order[j]] > -key[x]; j--)
            order[j + 1] = order[j];
        order[j + 1] = x;
    }
    const int64_t *nf = S->P->nb_first, *nb = S->P->nb;
    for (int64_t i = 0; i < ns && i < KNOT_TRIES; i++) {
        const int64_t x = order[i], u = S->route[x][S->pos[x]];
        ++S->fgen;
        for (int64_t j = 0; j < ns; j++)
            if (nodes[j] != u)
                S->fstamp[nodes[j]] = S->fgen;
        S->fstamp[S->want[x]] = S->fgen;
        int room = 0;
        for (int64_t j = nf[u]; j < nf[u + 1] && !room; j++)
            room = S->free_[nb[j]] > 0 && S->fstamp[nb[j]] != S->fgen;
        if (!room)
            continue;
        const int64_t m = d_path(S, u, S->goal[x], (int64_t)1 << 30);
        if (m < 2 || S->free_[S->path[1]] <= 0)
            continue;
        if (!d_may_adapt(S, x, t))
            continue;
        S->want[x] = NO;
        d_take(S, x, m);
        d_go(S, x, t, depth + 1);
        return 1;
    }
    return 0;
}

static void d_go(DState *S, int64_t r, double t, int64_t depth) {
    if (S->failed)
        return;
    const int64_t u = S->route[r][S->pos[r]];
    if (S->pos[r] == S->rlen[r] - 1) { /* arrived: off the floor */
        S->done[r] = 1;
        S->wleave_bits[r].a[S->wleave_bits[r].n - 1] = d_bits(t);
        o_set(S, r, NO);
        const int64_t c = c_leave(S, r);
        d_release(S, u, t);
        if (c != NO)
            d_wake(S, c, t);
        return;
    }
    const int64_t v = S->route[r][S->pos[r] + 1];
    if (c_blocked(S, r, u, v)) {
        if (depth < DEPTH && d_detour(S, r, t, S->of[v])) {
            d_go(S, r, t, depth + 1);
            return;
        }
        S->want[r] = v;
        if (s_add(&S->ruled[S->of[v]], r) < 0)
            S->failed = 1;
        c_wait(S, r, u, v);
        return;
    }
    if (S->free_[v] > 0) {
        c_enter(S, r, u, v);
        d_move(S, r, t);
        return;
    }
    S->want[r] = v;
    q_push(S, v, r);
    if (!d_resolve(S, r, t, depth))
        d_at(S, t + S->P->patience, 1, r);
}

static int detour(const Detour *P) {
    const int64_t R = P->robots, F = P->floors;
    const size_t nr = (size_t)(R > 0 ? R : 1), nf = (size_t)(F > 0 ? F : 1);
    DState S;
    memset(&S, 0, sizeof S);
    S.P = P;
#define ALLOC(x, count) (S.x = PyMem_RawCalloc((count), sizeof(*S.x)))
    int ok = ALLOC(of, nf) && ALLOC(chain_first, nf + 1) && ALLOC(chain, nf) && ALLOC(side0, nf)
             && ALLOC(inside, 2 * nf) && ALLOC(closed, nf) && ALLOC(cwait, 2 * nf)
             && ALLOC(ruled, nf) && ALLOC(way_c, nr) && ALLOC(way_k, nr) && ALLOC(route, nr)
             && ALLOC(rlen, nr) && ALLOC(pos, nr) && ALLOC(goal, nr) && ALLOC(want, nr)
             && ALLOC(done, nr) && ALLOC(taken, nr) && ALLOC(lo, nr) && ALLOC(asked, nr)
             && ALLOC(adapt_t, nr) && ALLOC(adapt_n, nr) && ALLOC(free_, nf) && ALLOC(onode, nr)
             && ALLOC(ohead, nf) && ALLOC(onext, nr) && ALLOC(oprev, nr) && ALLOC(qkey, nf)
             && ALLOC(wnode, nr) && ALLOC(wleave_bits, nr) && ALLOC(wwait_bits, nr)
             && ALLOC(prev, nf) && ALLOC(depth, nf) && ALLOC(vstamp, nf) && ALLOC(fstamp, nf)
             && ALLOC(queue, nf) && ALLOC(kstamp, nr) && ALLOC(stack, nr + 1)
             && ALLOC(seen, nr + 1) && ALLOC(path, nf);
#undef ALLOC
    int64_t *narrow = PyMem_RawCalloc(nf, sizeof(int64_t)), *mark = PyMem_RawCalloc(nf, sizeof(int64_t));
    int64_t *part = PyMem_RawCalloc(2 * nf, sizeof(int64_t));
    S.hcap = 2 * (int64_t)nr + 2;
    S.heap = PyMem_RawMalloc(sizeof(Event) * (size_t)S.hcap);
    ok = ok && narrow && mark && part && S.heap;
    if (ok) {
        const int64_t *nbf = P->nb_first, *nb = P->nb, *servers = P->servers;
        for (int64_t i = 0; i < S.hcap; i++)
            S.heap[i] = END;
        /* the corridors: chains of one-robot passages (corridors.py's _passage, _chain) */
        for (int64_t v = 0; v < F; v++) {
            S.of[v] = NO;
            const int64_t deg = nbf[v + 1] - nbf[v];
            int passage = deg <= 1;
            if (deg == 2) {
                const int64_t a = nb[nbf[v]], b = nb[nbf[v] + 1];
                passage = 1;
                for (int64_t i = nbf[a]; i < nbf[a + 1] && passage; i++)
                    for (int64_t j = nbf[b]; j < nbf[b + 1]; j++)
                        if (nb[i] == nb[j] && nb[i] != v) {
                            passage = 0;
                            break;
                        }
            }
            narrow[v] = servers[v] == 1 && passage;
        }
        int64_t len = 0;
        for (int64_t v = 0; v < F; v++) {
            if (!narrow[v] || mark[v])
                continue;
            mark[v] = 1;
            int64_t firsts[2], nfirst = 0, ends[2][2] = {{0, 0}, {0, 0}}, used = 0, nends = 0;
            for (int64_t j = nbf[v]; j < nbf[v + 1] && nfirst < 2; j++)
                if (narrow[nb[j]])
                    firsts[nfirst++] = nb[j];
            for (int64_t f = 0; f < nfirst; f++) {
                int64_t prev = v, cur = firsts[f], a = used;
                while (narrow[cur] && !mark[cur]) {
                    mark[cur] = 1;
                    part[used++] = cur;
                    int64_t nxt = NO;
                    for (int64_t j = nbf[cur]; j < nbf[cur + 1]; j++) {
                        const int64_t u = nb[j];
                        if (u != prev && narrow[u] && !mark[u]) {
                            nxt = u;
                            break;
                        }
                    }
                    if (nxt == NO)
                        break;
                    prev = cur, cur = nxt;
                }
                ends[nends][0] = a, ends[nends][1] = used, nends++;
            }
            const int64_t c = S.ncorr++, start = len;
            S.chain_first[c] = start;
            if (nends > 0)
                for (int64_t i = ends[0][1] - 1; i >= ends[0][0]; i--)
                    S.chain[len++] = part[i];
            S.chain[len++] = v;
            if (nends > 1)
                for (int64_t i = ends[1][0]; i < ends[1][1]; i++)
                    S.chain[len++] = part[i];
            used = 0;
            for (int64_t i = start; i < len; i++)
                S.of[S.chain[i]] = c;
            S.side0[c] = NO;
            if (len - start == 1) { /* side 0: the smallest outside neighbour */
                for (int64_t j = nbf[v]; j < nbf[v + 1]; j++)
                    if (nb[j] != v && (S.side0[c] == NO || nb[j] < S.side0[c]))
                        S.side0[c] = nb[j];
            }
            S.closed[c] = NO;
        }
        S.chain_first[S.ncorr] = len;
        for (int64_t v = 0; v < F; v++)
            S.free_[v] = servers[v], S.ohead[v] = NO;
        for (int64_t r = 0; r < R; r++) {
            S.way_c[r] = NO, S.onode[r] = NO, S.want[r] = NO, S.adapt_t[r] = NAN;
            const int64_t a = P->first[r], b = P->first[r + 1];
            S.lo[r] = a;
            S.route[r] = (int64_t *)P->node + a, S.rlen[r] = b - a;
            S.done[r] = a == b;
            if (a == b)
                continue;
            S.goal[r] = P->node[b - 1];
            o_set(&S, r, P->node[a]);
            S.free_[P->node[a]]--;
            /* corridors.py's start: inside a corridor, it goes the way it leaves by */
            const int64_t c = S.of[P->node[a]];
            if (c != NO) {
                int64_t j = a;
                while (j < b && S.of[P->node[j]] == c)
                    j++;
                if (j < b) {
                    const int64_t k = 1 - c_side(&S, c, P->node[j], P->node[j - 1]);
                    S.inside[2 * c + k]++;
                    S.way_c[r] = c, S.way_k[r] = k;
                }
            }
            way_add(&S, r, P->node[a], 0.0);
            d_at(&S, P->start[r] + P->dur[a], 0, r);
        }
        const int64_t most = EVENTS_PER_STAY * (P->n + 1); /* (robots going round for ever) */
        while (S.size > 0 && !S.failed && S.made <= most) {
            const Event ev = pop(S.heap, &S.size);
            const double t = ev.t;
            const int64_t r = ev.stay / 2, kind = ev.stay % 2;
            if (S.done[r])
                continue;
            if (kind == 0) { /* its stay is over: on to the next node */
                S.asked[r] = t;
                d_go(&S, r, t, 0);
                continue;
            }
            const int64_t v = S.want[r]; /* patience over: a knot, or pushed through */
            const int64_t c = v >= 0 ? S.of[v] : NO;
            if (v < 0 || (c != NO && l_find(&S.ruled[c], r) >= 0) || S.free_[v] > 0)
                continue;
            if (!d_resolve(&S, r, t, 0)) {
                c_enter(&S, r, S.route[r][S.pos[r]], v);
                d_move(&S, r, t);
            }
        }
        ok = !S.failed;
        /* each stay at the next visit of its node, in order; a stay gone round leaves when
         * the next matched one does */
        for (int64_t r = 0; r < R && ok; r++) {
            const int64_t a = P->first[r], b = P->first[r + 1];
            const List *wn = &S.wnode[r];
            int64_t i = 0;
            double *leave = PyMem_RawMalloc(sizeof(double) * (size_t)(b - a + 1));
            double *wait = PyMem_RawMalloc(sizeof(double) * (size_t)(b - a + 1));
            if (!leave || !wait) {
                PyMem_RawFree(leave), PyMem_RawFree(wait);
                ok = 0;
                break;
            }
            for (int64_t e = a; e < b; e++) {
                int64_t k = i;
                while (k < wn->n && wn->a[k] != P->node[e])
                    k++;
                leave[e - a] = NAN, wait[e - a] = 0.0;
                if (k < wn->n) {
                    wait[e - a] = bits_d(S.wwait_bits[r].a[k]);
                    leave[e - a] = bits_d(S.wleave_bits[r].a[k]);
                    i = k + 1;
                }
            }
            double later = NAN;
            for (int64_t e = b - 1; e >= a; e--) {
                if (isnan(leave[e - a]))
                    leave[e - a] = later;
                else
                    later = leave[e - a];
            }
            for (int64_t e = a; e < b; e++) {
                const double late = leave[e - a] - P->naive[e]; /* (NaN: never left) */
                P->feats[2 * e] = late > 0.0 ? scaled(late) : 0.0f;
                P->feats[2 * e + 1] = scaled(wait[e - a]);
            }
            PyMem_RawFree(leave), PyMem_RawFree(wait);
        }
    }
    for (int64_t r = 0; S.taken && r < R; r++)
        if (S.taken[r])
            PyMem_RawFree(S.route[r]);
    for (int64_t r = 0; S.wnode && S.wleave_bits && S.wwait_bits && r < R; r++) {
        PyMem_RawFree(S.wnode[r].a), PyMem_RawFree(S.wleave_bits[r].a);
        PyMem_RawFree(S.wwait_bits[r].a);
    }
    for (int64_t v = 0; S.qkey && v < F; v++)
        PyMem_RawFree(S.qkey[v].a);
    for (int64_t c = 0; S.ruled && c < F; c++)
        PyMem_RawFree(S.ruled[c].a);
    for (int64_t c = 0; S.cwait && c < 2 * F; c++)
        PyMem_RawFree(S.cwait[c].a);
    void *all[] = {S.of, S.chain_first, S.chain, S.side0, S.inside, S.closed, S.cwait, S.ruled,
                   S.way_c, S.way_k, S.route, S.rlen, S.pos, S.goal, S.want, S.done, S.taken,
                   S.lo, S.asked, S.adapt_t, S.adapt_n, S.free_, S.onode, S.ohead, S.onext,
                   S.oprev, S.qkey, S.wnode, S.wleave_bits, S.wwait_bits, S.prev, S.depth,
                   S.vstamp, S.fstamp, S.queue, S.kstamp, S.stack, S.seen, S.path, S.heap,
                   narrow, mark, part};
    for (size_t i = 0; i < sizeof all / sizeof all[0]; i++)
        PyMem_RawFree(all[i]);
    return ok ? 0 : -1;
}

#define AT(x, type) ((type)(uintptr_t)(x))

/* ``leave_many``: the networks are taken by ``threads`` threads, each the next one not yet
 * taken (the planner's predictor simulates one to three a candidate route, every candidate
 * at once). */
typedef struct {
    const Net *nets;       /* the networks, or */
    const Replay *replays; /* the replays, or */
    const Detour *detours; /* the replays with the ways round */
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
        if ((P->nets ? simulate(&P->nets[i]) : P->replays ? replay(&P->replays[i])
                                                           : detour(&P->detours[i])) < 0)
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
    Pool P = {nets, NULL, NULL, m, 0, 0};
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
    Pool P = {NULL, reps, NULL, m, 0, 0};
    const int failed = run_pool(&P, threads);
    PyMem_RawFree(reps);
    if (failed)
        return PyErr_NoMemory();
    Py_RETURN_NONE;
}

static PyObject *detour_many(PyObject *self, PyObject *args) {
    Py_ssize_t m, threads;
    unsigned long long at;
    double step_s, patience;
    if (!PyArg_ParseTuple(args, "nnKdd", &m, &threads, &at, &step_s, &patience))
        return NULL;
    const int64_t *spec = AT(at, const int64_t *); /* m rows of REPLAY_SPEC (see detour) */
    Detour *ds = PyMem_RawMalloc(sizeof(Detour) * (size_t)(m > 0 ? m : 1));
    if (!ds)
        return PyErr_NoMemory();
    for (Py_ssize_t i = 0; i < m; i++) {
        const int64_t *r = spec + REPLAY_SPEC * i;
        if (r[1] >= PUSHED) {
            PyMem_RawFree(ds);
            PyErr_SetString(PyExc_ValueError, "too many robots for the replay");
            return NULL;
        }
        ds[i] = (Detour){r[0], r[1], r[2], AT(r[3], const int64_t *), AT(r[6], const int64_t *),
                         AT(r[7], const int64_t *), AT(r[11], const int64_t *),
                         AT(r[12], const int64_t *), AT(r[4], const double *),
                         AT(r[5], const double *), AT(r[8], const double *),
                         AT(r[9], const double *), AT(r[10], float *), step_s, patience};
    }
    Pool P = {NULL, NULL, ds, m, 0, 0};
    const int failed = run_pool(&P, threads);
    PyMem_RawFree(ds);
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
    {"detour_many", detour_many, METH_VARARGS,
     "detour_many(m, threads, spec, step_s, patience): the floor replayed with the local "
     "planner's ways round (one-way corridors, detours, a knot's way out), the delay and wait "
     "of every stay of m fleets, as features, on up to ``threads`` threads; spec: the address "
     "of an (m, 13) int64 array, a row a fleet (see network.c)."},
    {NULL, NULL, 0, NULL}};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "network",
                                    "The floor as a network of queues (see network.c).", -1,
                                    methods};

PyMODINIT_FUNC PyInit_network(void) { return PyModule_Create(&module); }
