/* HEAT's message-passing hop at inference, node by node (model.py's EtaModel.heat, where it
 * is written as PyTorch operations: a dozen passes over the edges and six sparse products
 * for every call, where the planner asks for a few hundred nodes at a time). model.py calls
 * this without autograd; training runs PyG's HEATConv (tested equal).
 *
 * For destination node v (row i; its incoming edges e = order[crow[i] .. crow[i + 1] - 1],
 * from src[e]), edges of type
 *   kind(e) = 0 (association, e < A), 1 (eta, A <= e < A + E), 2 (reverse),
 * eta edge eta(e) = (e - A) mod E for the other two:
 *   emb_e   = leaky(eta_attr[eta(e)] W_emb^T + b_emb), 0 for association edges
 *   logit_e = leaky(att_dst[v] + att_src[src] + a_type[kind] + emb_e . wa_emb)   (per head)
 *   alpha   = softmax of the logits over v's edges (per head; PyG's: minus the max, and
 *             1e-16 added to the sum)
 *   out[v]  = sum_e alpha_e msg[src] + (sum_e alpha_e emb_e) W_lin_emb^T + xp[v]
 *             + (v has edges) b_lin                                   (per head, heads
 *                                                                       concatenated)
 * The buffers are raw addresses of contiguous float32 tensors (the indices int64), as
 * model.py passes them. */

#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <stdint.h>
#include <string.h>

#include "vec.h"

#define MAX_HIDDEN 512
#define MAX_HEADS 8
#define MAX_EMB 64
#define MAX_ATTR 64

typedef struct {
    Py_ssize_t rows, hid, heads, attrs, embs, n_assoc, n_eta;
    float slope;
    const int64_t *crow, *order, *src, *dst; /* dst: each row's node (NULL: row i is node i) */
    const float *att_dst, *att_src, *msg, *xp, *eta_attr;
    const float *w_emb_t, *b_emb, *wa_emb, *a_type, *w_lin_emb_t, *b_lin;
    float *out;
} Hop;

#define AHEAD 8 /* edges */

static inline float leaky(float x, float slope) { return x > 0.0f ? x : x * slope; }

/* The eta edge of joint edge o (an eta edge or its reverse: A <= o < A + 2E). */
static inline Py_ssize_t eta_of(const Hop *H, int64_t o) {
    const Py_ssize_t e = o - H->n_assoc;
    return e < H->n_eta ? e : e - H->n_eta;
}

/* Row i's output, its edges' embeddings and logits in ``emb`` (deg x embs) and ``lg``
 * (heads x deg, then their softmax weights). */
CLONES
static void hop_row(const Hop *H, Py_ssize_t i, float *emb, float *lg) {
    const Py_ssize_t hid = H->hid, heads = H->heads, embs = H->embs, attrs = H->attrs;
    const Py_ssize_t lo = H->crow[i], deg = H->crow[i + 1] - lo;
    const Py_ssize_t v = H->dst != NULL ? H->dst[i] : i;
    for (Py_ssize_t e = 0; e < deg; e++) {
        if (e + AHEAD < deg) { /* an edge's rows are scattered over tables larger than the
                                * caches: asked for ahead of their turn (its message's for
                                * the sums below) */
            const int64_t o = H->order[lo + e + AHEAD], s = H->src[lo + e + AHEAD];
            if (o >= H->n_assoc)
                __builtin_prefetch(H->eta_attr + eta_of(H, o) * attrs);
            __builtin_prefetch(H->att_src + s * heads);
            for (Py_ssize_t j = 0; j < hid; j += 16)
                __builtin_prefetch(H->msg + s * hid + j);
        }
        const int64_t o = H->order[lo + e], s = H->src[lo + e];
        const int kind = (o >= H->n_assoc) + (o >= H->n_assoc + H->n_eta);
        float *em = emb + e * embs;
        if (kind == 0) {
            for (Py_ssize_t j = 0; j < embs; j++)
                em[j] = 0.0f;
        } else {
            const float *a = H->eta_attr + eta_of(H, o) * attrs;
            for (Py_ssize_t j = 0; j < embs; j++)
                em[j] = H->b_emb[j];
            for (Py_ssize_t c = 0; c < attrs; c++)
                for (Py_ssize_t j = 0; j < embs; j++)
                    em[j] += a[c] * H->w_emb_t[c * embs + j];
            for (Py_ssize_t j = 0; j < embs; j++)
                em[j] = leaky(em[j], H->slope);
        }
        for (Py_ssize_t k = 0; k < heads; k++) {
            float dot = 0.0f;
            for (Py_ssize_t j = 0; j < embs; j++)
                dot += em[j] * H->wa_emb[k * embs + j];
            const float x = H->att_dst[v * heads + k] + H->att_src[s * heads + k]
                            + H->a_type[kind * heads + k] + dot;
            lg[k * deg + e] = leaky(x, H->slope);
        }
    }
    for (Py_ssize_t k = 0; k < heads; k++) { /* the softmax over v's edges */
        float *l = lg + k * deg, top = -INFINITY, sum = 0.0f;
        for (Py_ssize_t e = 0; e < deg; e++)
            top = l[e] > top ? l[e] : top;
        for (Py_ssize_t e = 0; e < deg; e++)
            l[e] -= top;
        exp_row(l, (int)deg);
        for (Py_ssize_t e = 0; e < deg; e++)
            sum += l[e];
        sum += 1e-16f;
        for (Py_ssize_t e = 0; e < deg; e++)
            l[e] /= sum;
    }
    const float *xp = H->xp + v * hid;
    for (Py_ssize_t k = 0; k < heads; k++) {
        float *out = H->out + (i * heads + k) * hid, pooled[MAX_EMB];
        const float *l = lg + k * deg;
        for (Py_ssize_t j = 0; j < hid; j++)
            out[j] = 0.0f;
        for (Py_ssize_t j = 0; j < embs; j++)
            pooled[j] = 0.0f;
        for (Py_ssize_t e = 0; e < deg; e++) {
            const float a = l[e];
            const float *m = H->msg + H->src[lo + e] * hid, *em = emb + e * embs;
            for (Py_ssize_t j = 0; j < hid; j += 8)
                store8(out + j, load8(out + j) + a * load8(m + j));
            for (Py_ssize_t j = 0; j < embs; j++)
                pooled[j] += a * em[j];
        }
        for (Py_ssize_t c = 0; c < embs; c++) {
            const float *w = H->w_lin_emb_t + c * hid;
            for (Py_ssize_t j = 0; j < hid; j += 8)
                store8(out + j, load8(out + j) + pooled[c] * load8(w + j));
        }
        for (Py_ssize_t j = 0; j < hid; j++)
            out[j] += xp[j] + (deg > 0 ? H->b_lin[j] : 0.0f);
    }
}

static PyObject *hop(PyObject *self, PyObject *args) {
    Hop H;
    unsigned long long a[16]; /* the buffers, in the order of the docstring */
    if (!PyArg_ParseTuple(args, "nnnnnnnfKKKKKKKKKKKKKKKK", &H.rows, &H.hid, &H.heads,
                          &H.attrs, &H.embs, &H.n_assoc, &H.n_eta, &H.slope, &a[0], &a[1],
                          &a[2], &a[3], &a[4], &a[5], &a[6], &a[7], &a[8], &a[9], &a[10],
                          &a[11], &a[12], &a[13], &a[14], &a[15]))
        return NULL;
    if (H.hid < 8 || H.hid > MAX_HIDDEN || H.hid % 8 != 0 || H.heads < 1
        || H.heads > MAX_HEADS || H.embs > MAX_EMB || H.attrs > MAX_ATTR || H.n_eta < 1) {
        PyErr_Format(PyExc_ValueError, "hidden width %zd, %zd heads, %zd-wide edge "
                     "embedding, %zd edge attributes, %zd eta edges: this hop takes widths "
                     "in multiples of 8 up to %d, up to %d heads, embeddings up to %d wide, "
                     "up to %d attributes and at least one eta edge", H.hid, H.heads, H.embs,
                     H.attrs, H.n_eta, MAX_HIDDEN, MAX_HEADS, MAX_EMB, MAX_ATTR);
        return NULL;
    }
#define AT(i, type) ((type)(uintptr_t)a[i])
    H.crow = AT(0, const int64_t *);
    H.order = AT(1, const int64_t *);
    H.src = AT(2, const int64_t *);
    H.dst = AT(3, const int64_t *);
    H.att_dst = AT(4, const float *);
    H.att_src = AT(5, const float *);
    H.msg = AT(6, const float *);
    H.xp = AT(7, const float *);
    H.eta_attr = AT(8, const float *);
    H.w_emb_t = AT(9, const float *);
    H.b_emb = AT(10, const float *);
    H.wa_emb = AT(11, const float *);
    H.a_type = AT(12, const float *);
    H.w_lin_emb_t = AT(13, const float *);
    H.b_lin = AT(14, const float *);
    H.out = AT(15, float *);
#undef AT
    Py_ssize_t most = 1; /* the most edges into one node: the scratch's size */
    for (Py_ssize_t i = 0; i < H.rows; i++) {
        const Py_ssize_t deg = H.crow[i + 1] - H.crow[i];
        most = deg > most ? deg : most;
    }
    float *scratch = PyMem_RawMalloc(sizeof(float) * (size_t)(most * (H.embs + H.heads)));
    if (scratch == NULL)
        return PyErr_NoMemory();
    Py_BEGIN_ALLOW_THREADS
    for (Py_ssize_t i = 0; i < H.rows; i++)
        hop_row(&H, i, scratch, scratch + most * H.embs);
    Py_END_ALLOW_THREADS
    PyMem_RawFree(scratch);
    Py_RETURN_NONE;
}

/* The edges into nodes ``rows`` (joint indices, each once; ``m`` of them), row by row, each
 * row's in the order of the whole graph's CSR by destination (a floor node's association
 * edges, then its eta edges, in edge order; a robot's reverse edges, in route order), where
 * the eta edges come robot by robot (robot r's are first[r] .. first[r + 1] - 1): ``crow``
 * (m + 1), ``order`` (joint edge ids) and ``src``, both at least A + 2E long. Returns how
 * many edges. (Tensors.edges_into in graph.py, for the hop: tested equal.) */
static PyObject *into(PyObject *self, PyObject *args) {
    Py_ssize_t m, n_floor, n_assoc, n_eta;
    unsigned long long a[10];
    if (!PyArg_ParseTuple(args, "nnnnKKKKKKKKKK", &m, &n_floor, &n_assoc, &n_eta, &a[0],
                          &a[1], &a[2], &a[3], &a[4], &a[5], &a[6], &a[7], &a[8], &a[9]))
        return NULL;
#define AT(i, type) ((type)(uintptr_t)a[i])
    const int64_t *rows = AT(0, const int64_t *), *assoc_src = AT(1, const int64_t *);
    const int64_t *a_order = AT(2, const int64_t *), *a_crow = AT(3, const int64_t *);
    const int64_t *eta_node = AT(4, const int64_t *), *eta_robot = AT(5, const int64_t *);
    const int64_t *first = AT(6, const int64_t *);
    int64_t *crow = AT(7, int64_t *), *order = AT(8, int64_t *), *src = AT(9, int64_t *);
#undef AT
    int64_t *where = PyMem_RawMalloc(sizeof(int64_t) * (size_t)(n_floor > 0 ? n_floor : 1));
    int64_t *at = PyMem_RawMalloc(sizeof(int64_t) * (size_t)(m > 0 ? m : 1));
    if (where == NULL || at == NULL) {
        PyMem_RawFree(where);
        PyMem_RawFree(at);
        return PyErr_NoMemory();
    }
    Py_BEGIN_ALLOW_THREADS
    for (Py_ssize_t f = 0; f < n_floor; f++)
        where[f] = -1;
    for (Py_ssize_t i = 0; i < m; i++) { /* each row's count, then where its edges begin */
        const int64_t v = rows[i];
        if (v < n_floor) {
            where[v] = i;
            at[i] = a_crow[v + 1] - a_crow[v];
        } else {
            at[i] = first[v - n_floor + 1] - first[v - n_floor];
        }
    }
    for (Py_ssize_t e = 0; e < n_eta; e++) {
        const int64_t i = where[eta_node[e]];
        if (i >= 0)
            at[i]++;
    }
    crow[0] = 0;
    for (Py_ssize_t i = 0; i < m; i++) {
        crow[i + 1] = crow[i] + at[i];
        at[i] = crow[i];
    }
    for (Py_ssize_t i = 0; i < m; i++) { /* association and reverse edges */
        const int64_t v = rows[i];
        if (v < n_floor) {
            for (int64_t j = a_crow[v]; j < a_crow[v + 1]; j++) {
                order[at[i]] = a_order[j];
                src[at[i]++] = assoc_src[a_order[j]];
            }
        } else {
            const int64_t r = v - n_floor;
            for (int64_t e = first[r]; e < first[r + 1]; e++) {
                order[at[i]] = n_assoc + n_eta + e;
                src[at[i]++] = eta_node[e];
            }
        }
    }
    for (Py_ssize_t e = 0; e < n_eta; e++) { /* eta edges, after a floor's association ones */
        const int64_t i = where[eta_node[e]];
        if (i >= 0) {
            order[at[i]] = n_assoc + e;
            src[at[i]++] = eta_robot[e] + n_floor;
        }
    }
    Py_END_ALLOW_THREADS
    PyMem_RawFree(where);
    PyMem_RawFree(at);
    return PyLong_FromSsize_t(crow[m]);
}

static PyMethodDef methods[] = {
    {"hop", hop, METH_VARARGS,
     "hop(rows, hidden, heads, attrs, embs, n_assoc, n_eta, slope, crow, order, src, dst, "
     "att_dst, att_src, msg, xp, eta_attr, w_emb_t, b_emb, wa_emb, a_type, w_lin_emb_t, "
     "b_lin, out): HEAT's hop into ``rows`` destination nodes (addresses of contiguous "
     "buffers; ``dst`` 0 where row i is node i; see heat.c)."},
    {"into", into, METH_VARARGS,
     "into(m, floors, n_assoc, n_eta, rows, assoc_src, assoc_order, assoc_crow, eta_node, "
     "eta_robot, first, crow, order, src) -> edges: the edges into ``rows`` nodes, in CSR "
     "order (addresses of contiguous int64 buffers; see heat.c)."},
    {NULL, NULL, 0, NULL}};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "heat",
                                    "HEAT's hop at inference, node by node (see heat.c).", -1,
                                    methods};

PyMODINIT_FUNC PyInit_heat(void) { return PyModule_Create(&module); }
