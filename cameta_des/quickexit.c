/* Ending the process at once on a signal while nothing is written yet (a command preparing a
 * huge map). Python runs its signal handlers only between bytecodes, never inside one long
 * call into compiled code (a World built by mypyc's C, a map cut into tiles), so a handler in
 * C does it: it writes its message to stderr and _exits with 128 + the signal. Both calls are
 * async-signal-safe. disarm() gives each signal back its previous action (Python's own).
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <signal.h>
#include <string.h>
#include <unistd.h>

#define MAX_SIGNALS 8

static char message[1024];
static size_t message_len;
static int armed[MAX_SIGNALS];
static struct sigaction before[MAX_SIGNALS];
static int n_armed;

static void on_signal(int signum) {
    ssize_t unused = write(2, message, message_len);
    (void)unused;
    _exit(128 + signum);
}

static PyObject *disarm(PyObject *self, PyObject *unused) {
    for (int i = 0; i < n_armed; i++)
        sigaction(armed[i], &before[i], NULL);
    n_armed = 0;
    Py_RETURN_NONE;
}

static PyObject *arm(PyObject *self, PyObject *args) {
    const char *text;
    Py_ssize_t len;
    PyObject *signals;
    if (!PyArg_ParseTuple(args, "y#O", &text, &len, &signals))
        return NULL;
    PyObject *seq = PySequence_Fast(signals, "signals: expected a sequence of ints");
    if (seq == NULL)
        return NULL;
    Py_ssize_t n = PySequence_Fast_GET_SIZE(seq);
    if (n_armed != 0 || n > MAX_SIGNALS || (size_t)len > sizeof message) {
        Py_DECREF(seq);
        PyErr_SetString(PyExc_ValueError, "already armed, or too many signals, or too long");
        return NULL;
    }
    memcpy(message, text, (size_t)len);
    message_len = (size_t)len;
    struct sigaction action;
    memset(&action, 0, sizeof action);
    action.sa_handler = on_signal;
    sigemptyset(&action.sa_mask);
    for (Py_ssize_t i = 0; i < n; i++) {
        int signum = (int)PyLong_AsLong(PySequence_Fast_GET_ITEM(seq, i));
        struct sigaction old;
        if ((signum == -1 && PyErr_Occurred()) || sigaction(signum, NULL, &old) != 0) {
            Py_DECREF(seq);
            disarm(self, NULL);
            return PyErr_Occurred() ? NULL : PyErr_SetFromErrno(PyExc_OSError);
        }
        if (old.sa_handler == SIG_IGN)  /* (a background job's SIGINT stays ignored) */
            continue;
        sigaction(signum, &action, &before[n_armed]);
        armed[n_armed++] = signum;
    }
    Py_DECREF(seq);
    Py_RETURN_NONE;
}

static PyMethodDef methods[] = {
    {"arm", arm, METH_VARARGS,
     "arm(message, signals): each signal (not ignored) writes message to stderr and ends "
     "the process with 128 + the signal, at once"},
    {"disarm", disarm, METH_NOARGS, "disarm(): the signals' previous actions again"},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "quickexit", NULL, -1, methods};

PyMODINIT_FUNC PyInit_quickexit(void) { return PyModule_Create(&module); }
