/* The ETA decoder's recurrence at inference, fused: every step of the GRU cell for every
 * robot of a batch in one call, each robot's row of a step in one pass (the products with
 * the weights included), the robots shared out among threads (a robot's steps
 * depend on nothing but its own). PyTorch makes a dozen passes over the batch at every step,
 * a third of the step's time in ``tanh``, and a Python loop over the steps. model.py calls
 * this at inference; without a C compiler the same recurrence runs as PyTorch operations
 * (tested equal).
 *
 * Robot i's step k (H hidden units; gates in PyTorch's order r, z, n; edges step-major: step
 * k's edges are rows at_k .. at_k + active[k] - 1, robot i's is row at_k + i, robots longest
 * first, so that those still on their route are a prefix), on eta edge e = edges[row]:
 *   edge  = relu(relu(attr[e] W_1^T + b_1) W_2^T + b_2 + up[floors + robot[e]] + up[node[e]])
 *                                                   (the edge updater: the eta edge's encoder
 *                                                    and its product folded into W_2, b_2;
 *                                                    ``up`` its product of each node)
 *   gh    = state W_hh^T + b_hh
 *   gi    = edge W_ih[:, :H]^T + b_ih + delay * w_fed   (the input: the updated eta edge,
 *                                                        then the delay fed back)
 *   r, z  = sigmoid(gi[:2H] + gh[:2H])
 *   c     = tanh(gi[2H:] + r * gh[2H:])
 *   state = lerp(c, state, z)                       (= (1 - z) c + z state)
 *   delay = delay + softplus(state . w_head + b_head)
 * where ``state`` and ``delay`` come from step k - 1 (or the initial ones at k = 0), and the
 * delay fed back is the actual one where ``known`` says so (IMS teacher forcing).
 *
 * The buffers are raw addresses of contiguous tensors (float32; ``known`` bool, ``active``
 * int64), as model.py passes them. */

#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <stdint.h>
#include <string.h>

#if defined(__unix__) || defined(__APPLE__)
#include <pthread.h>
#define HAVE_THREADS 1
#endif

#define MAX_HIDDEN 512
#define MAX_THREADS 64
#define BLOCK 6 /* robots whose products are made together: 6 x 16 sums in registers */

#include "vec.h"

typedef struct {
    Py_ssize_t steps, hid;
    const int64_t *active;
    Py_ssize_t attrs, floors;
    const int64_t *edges, *robot, *node;
    const float *attr, *w_1t, *b_1, *w_2t, *b_2, *up;
    const float *w_ih_t, *b_ih, *w_fed, *w_hh_t, *b_hh, *w_head;
    float b_head;
    const float *state0, *delay0, *actual;
    const unsigned char *known;
    float *states, *delays;
    Py_ssize_t first, end; /* this job's robots */
    const Py_ssize_t *at; /* each step's first row (and the end) */
} Job;

/* out[q] = x[q] w + b for the BLOCK rows x[q] (H wide; w: H x width, width a multiple of
 * 8), 16 (then 8) columns at a time, their sums in registers. */
static inline __attribute__((always_inline)) void product(Py_ssize_t hid, Py_ssize_t width,
                                                          const float *const x[BLOCK],
                                                          const float *w, const float *b,
                                                          float *out) {
    Py_ssize_t j = 0;
    for (; j + 16 <= width; j += 16) {
        v8 a[BLOCK][2];
        for (int q = 0; q < BLOCK; q++) {
            a[q][0] = load8(b + j);
            a[q][1] = load8(b + j + 8);
        }
        for (Py_ssize_t k = 0; k < hid; k++) {
            const v8 w0 = load8(w + k * width + j), w1 = load8(w + k * width + j + 8);
            for (int q = 0; q < BLOCK; q++) {
                a[q][0] += x[q][k] * w0;
                a[q][1] += x[q][k] * w1;
            }
        }
        for (int q = 0; q < BLOCK; q++) {
            store8(out + q * width + j, a[q][0]);
            store8(out + q * width + j + 8, a[q][1]);
        }
    }
    for (; j < width; j += 8) {
        v8 a[BLOCK];
        for (int q = 0; q < BLOCK; q++)
            a[q] = load8(b + j);
        for (Py_ssize_t k = 0; k < hid; k++) {
            const v8 w0 = load8(w + k * width + j);
            for (int q = 0; q < BLOCK; q++)
                a[q] += x[q][k] * w0;
        }
        for (int q = 0; q < BLOCK; q++)
            store8(out + q * width + j, a[q]);
    }
}

/* The edge updater's output for the BLOCK rows ``rows``: e[q] points at row q's, in
 * ``upd``. */
static inline __attribute__((always_inline)) void edge_rows(const Job *J,
                                                            const Py_ssize_t rows[BLOCK],
                                                            const float *e[BLOCK],
                                                            float *upd) {
    const Py_ssize_t hid = J->hid, attrs = J->attrs;
    float first[BLOCK * MAX_HIDDEN];
    const float *x[BLOCK];
    for (int q = 0; q < BLOCK; q++) {
        const float *a = J->attr + J->edges[rows[q]] * attrs;
        float *f = first + q * hid;
        for (Py_ssize_t j = 0; j < hid; j++)
            f[j] = J->b_1[j];
        for (Py_ssize_t c = 0; c < attrs; c++)
            for (Py_ssize_t j = 0; j < hid; j++)
                f[j] += a[c] * J->w_1t[c * hid + j];
        for (Py_ssize_t j = 0; j < hid; j++)
            f[j] = f[j] > 0.0f ? f[j] : 0.0f;
        x[q] = f;
    }
    product(hid, hid, x, J->w_2t, J->b_2, upd);
    for (int q = 0; q < BLOCK; q++) {
        const Py_ssize_t edge = J->edges[rows[q]];
        const float *ur = J->up + (J->floors + J->robot[edge]) * hid;
        const float *un = J->up + J->node[edge] * hid;
        float *u = upd + q * hid;
        for (Py_ssize_t j = 0; j < hid; j++) {
            const float v = u[j] + ur[j] + un[j];
            u[j] = v > 0.0f ? v : 0.0f;
        }
        e[q] = u;
    }
}

/* The rest of the step for one robot: ``gi``, ``gh`` its products (biased). */
static inline __attribute__((always_inline)) void gates_row(const Job *J, const float *gi,
                                                            const float *gh, const float *s,
                                                            float d, float *out,
                                                            float *delay_out) {
    float pre[3 * MAX_HIDDEN];
    const int hid = (int)J->hid, two = 2 * hid;
    const float *w_fed = J->w_fed, *w_head = J->w_head;
    for (int j = 0; j < two; j++) /* -(r, z pre-activations): sigmoid = 1 / (1 + exp(-x)) */
        pre[j] = -(gi[j] + d * w_fed[j] + gh[j]);
    exp_row(pre, two);
    for (int j = 0; j < two; j++)
        pre[j] = 1.0f / (1.0f + pre[j]);
    for (int j = 0; j < hid; j++) /* tanh(x) = 2 sigmoid(2x) - 1 */
        pre[two + j] = -2.0f * (gi[two + j] + d * w_fed[two + j] + pre[j] * gh[two + j]);
    exp_row(pre + two, hid);
    for (int j = 0; j < hid; j++) {
        const float c = 2.0f / (1.0f + pre[two + j]) - 1.0f, z = pre[hid + j];
        /* torch.lerp(c, s, z), its two forms as PyTorch takes them */
        out[j] = z < 0.5f ? c + z * (s[j] - c) : s[j] - (s[j] - c) * (1.0f - z);
    }
    v8 part = {0};  /* the head's product in eight sums, so that it vectorizes */
    for (int j = 0; j < hid; j += 8)
        part += load8(out + j) * load8(w_head + j);
    float dot = J->b_head;
    for (int l = 0; l < 8; l++)
        dot += part[l];
    /* softplus as torch's (beta 1, linear above 20) */
    *delay_out = d + (dot > 20.0f ? dot : log1pf(expf(dot)));
}

/* A job's robots six at a time, each six through all their steps (the robots' parts, the
 * state just written and its delay stay in cache from one step to the next: 16 % faster on
 * one thread than step after step over every robot, the same arithmetic). */
CLONES
static void run(const Job *J) {
    const Py_ssize_t hid = J->hid, gates = 3 * hid;
    float gi[BLOCK * 3 * MAX_HIDDEN], gh[BLOCK * 3 * MAX_HIDDEN], upd[BLOCK * MAX_HIDDEN];
    const Py_ssize_t *at = J->at;
    for (Py_ssize_t i = J->first; i < J->end; i += BLOCK) {
        const Py_ssize_t last = i + BLOCK < J->end ? i + BLOCK : J->end;
        for (Py_ssize_t k = 0; k < J->steps; k++) {
            const Py_ssize_t n = J->active[k], end = n < last ? n : last;
            if (end <= i) /* longest first: none of the six is still on its route */
                break;
            const Py_ssize_t m = end - i;
            const float *s[BLOCK], *e[BLOCK];
            Py_ssize_t rows[BLOCK];
            float d[BLOCK];
            for (Py_ssize_t q = 0; q < BLOCK; q++) {
                const Py_ssize_t r = i + (q < m ? q : m - 1); /* a short block repeats a row */
                rows[q] = at[k] + r;
                if (k == 0) {
                    s[q] = J->state0 + r * hid;
                    d[q] = J->delay0[r];
                } else {
                    const Py_ssize_t row = at[k - 1] + r;
                    s[q] = J->states + row * hid;
                    d[q] = J->known != NULL && J->known[row] ? J->actual[row] : J->delays[row];
                }
            }
            edge_rows(J, rows, e, upd);
            product(hid, gates, e, J->w_ih_t, J->b_ih, gi);
            product(hid, gates, s, J->w_hh_t, J->b_hh, gh);
            for (Py_ssize_t q = 0; q < m; q++) {
                const Py_ssize_t row = at[k] + i + q;
                gates_row(J, gi + q * gates, gh + q * gates, s[q], d[q],
                          J->states + row * hid, J->delays + row);
            }
        }
    }
}

#ifdef HAVE_THREADS
static void *run_thread(void *job) {
    run((const Job *)job);
    return NULL;
}
#endif

static PyObject *recur(PyObject *self, PyObject *args) {
    Job J;
    unsigned long long a[22]; /* the buffers, in the order of the docstring */
    int threads;
    if (!PyArg_ParseTuple(args, "nnnnKKKKKKKKKKKKKKKKfKKKKKKi", &J.steps, &J.hid, &J.attrs,
                          &J.floors, &a[0], &a[1], &a[2], &a[3], &a[4], &a[5], &a[6], &a[7],
                          &a[8], &a[9], &a[10], &a[11], &a[12], &a[13], &a[14], &a[15],
                          &J.b_head, &a[16], &a[17], &a[18], &a[19], &a[20], &a[21],
                          &threads))
        return NULL;
    if (J.hid < 8 || J.hid > MAX_HIDDEN || J.hid % 8 != 0) {
        PyErr_Format(PyExc_ValueError, "hidden width %zd: this recurrence takes multiples of "
                     "8 up to %d", J.hid, MAX_HIDDEN);
        return NULL;
    }
#define AT(i, type) ((type)(uintptr_t)a[i])
    J.active = AT(0, const int64_t *);
    J.edges = AT(1, const int64_t *);
    J.robot = AT(2, const int64_t *);
    J.node = AT(3, const int64_t *);
    J.attr = AT(4, const float *);
    J.w_1t = AT(5, const float *);
    J.b_1 = AT(6, const float *);
    J.w_2t = AT(7, const float *);
    J.b_2 = AT(8, const float *);
    J.up = AT(9, const float *);
    J.w_ih_t = AT(10, const float *);
    J.b_ih = AT(11, const float *);
    J.w_fed = AT(12, const float *);
    J.w_hh_t = AT(13, const float *);
    J.b_hh = AT(14, const float *);
    J.w_head = AT(15, const float *);
    J.state0 = AT(16, const float *);
    J.delay0 = AT(17, const float *);
    J.actual = AT(18, const float *);
    J.known = AT(19, const unsigned char *);
    J.states = AT(20, float *);
    J.delays = AT(21, float *);
#undef AT
    const Py_ssize_t robots = J.steps > 0 ? J.active[0] : 0;
    Py_ssize_t rows = 0;
    Py_ssize_t *at = PyMem_RawMalloc(sizeof(Py_ssize_t) * (size_t)(J.steps + 1));
    if (at == NULL)
        return PyErr_NoMemory();
    for (Py_ssize_t k = 0; k < J.steps; k++) {
        at[k] = rows;
        rows += J.active[k];
    }
    at[J.steps] = rows;
    J.at = at;
    /* the robots shared out in runs of about equal rows, none under 2,000 rows: a robot's
     * rows are the steps it is still on its route, longest first */
    if (threads > MAX_THREADS)
        threads = MAX_THREADS;
    if (threads > rows / 2000)
        threads = (int)(rows / 2000);
    if (threads < 1)
        threads = 1;
    Job jobs[MAX_THREADS];
    Py_BEGIN_ALLOW_THREADS
    Py_ssize_t first = 0, done = 0, k = J.steps;
    for (int t = 0; t < threads; t++) {
        Py_ssize_t end = first;
        const Py_ssize_t goal = rows * (t + 1) / threads;
        while (end < robots && (done < goal || t == threads - 1)) {
            while (k > 0 && J.active[k - 1] <= end) /* robot ``end`` has ``k`` steps */
                k--;
            done += k;
            end++;
        }
        jobs[t] = J;
        jobs[t].first = first;
        jobs[t].end = end;
        first = end;
    }
#ifdef HAVE_THREADS
    pthread_t ids[MAX_THREADS];
    int started[MAX_THREADS] = {0};
    pthread_attr_t attr; /* a stack of its own size: run's buffers need ~100 KB */
    const int sized = pthread_attr_init(&attr) == 0;
    if (sized)
        pthread_attr_setstacksize(&attr, 1 << 20);
    for (int t = 1; t < threads; t++)
        started[t] = pthread_create(&ids[t], sized ? &attr : NULL, run_thread, &jobs[t]) == 0;
    if (sized)
        pthread_attr_destroy(&attr);
    run(&jobs[0]);
    for (int t = 1; t < threads; t++) {
        if (started[t])
            pthread_join(ids[t], NULL);
        else
            run(&jobs[t]); /* no thread for it: here, after the first */
    }
#else
    for (int t = 0; t < threads; t++)
        run(&jobs[t]);
#endif
    Py_END_ALLOW_THREADS
    PyMem_RawFree(at);
    Py_RETURN_NONE;
}

static PyMethodDef methods[] = {
    {"recur", recur, METH_VARARGS,
     "recur(steps, hidden, attrs, floors, active, edges, robot, node, attr, w_1t, b_1, w_2t, "
     "b_2, up, w_ih_t, b_ih, w_fed, w_hh_t, b_hh, w_head, b_head, state0, delay0, actual, "
     "known, states, delays, threads): the decoder's recurrence, the edge updater included "
     "(addresses of contiguous buffers; ``actual`` and ``known`` 0 without teacher forcing; "
     "see gru.c)."},
    {NULL, NULL, 0, NULL}};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "gru",
                                    "The ETA decoder's recurrence, fused (see gru.c).", -1,
                                    methods};

PyMODINIT_FUNC PyInit_gru(void) { return PyModule_Create(&module); }
