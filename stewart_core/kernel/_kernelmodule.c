/*
 * _kernelmodule.c: the CPython binding of the C kernel (module stewart_core.kernel._kernel).
 *
 * Deliberately thin: stewart_core/kernel/__init__.py and dynamics.py do the API work; this file
 * only moves doubles.  No numpy C API (numpy is not a build dependency): inputs are read from
 * tuples/lists of numbers or from any buffer of doubles, and results are written as sk_result
 * structs into a caller-provided writable buffer (a preallocated numpy array).
 *
 *   Model(params, variant)            the kernel's sk_model, built by sk_model_init; params are
 *                                     174 numbers in PARAM_SPECS order; ValueError(message)
 *   validate(params) -> (index, msg)  sk_params_validate: (-1, "") when valid
 *   evaluate(model, pose, pose_dot, pose_ddot, f_ext, m_ext, out) -> status
 *                                     one sample; out: writable buffer of RESULT_BYTES
 *   evaluate_jacobian(model, pose, pose_dot, pose_ddot, f_ext, m_ext, out, jac) -> status
 *                                     sk_evaluate_jacobian: one sample into out (RESULT_BYTES)
 *                                     and its Jacobian into jac (JAC_ROWS x JAC_COLS doubles)
 *   evaluate_result(model, pose, pose_dot, pose_ddot, f_ext, m_ext) -> result or None
 *                                     the single-pose API path in one call (see bind_result)
 *   evaluate_jacobian_result(model, pose, pose_dot, pose_ddot, f_ext, m_ext, jac) -> result or None
 *                                     the same with sk_evaluate_jacobian, the Jacobian into jac
 *   evaluate_batch(model, poses, pose_dots, pose_ddots, f_ext, m_ext, out) -> first invalid
 *                                     N samples (C-contiguous doubles: (N,6) x3, (N,3) or (3,)
 *                                     x2, out N * RESULT_BYTES); returns the index of the first
 *                                     sample with a NaN/inf input, or -1; releases the GIL
 *   forward(model, pose, pose_dot, actuator_force or None, f_ext, m_ext, out) -> status
 *                                     sk_forward_dynamics (None: sk_mass_matrix_bias) into out
 *                                     (FORWARD_BYTES; FORWARD_OFFSETS: offsetof of its 5 fields)
 *   forward_batch(model, poses, pose_dots, actuator_forces or None, f_ext, m_ext, out) -> first invalid
 *                                     sk_forward_dynamics_batch; like evaluate_batch
 *   RESULT_FIELDS, RESULT_BYTES      (name, offsetof, "float64" | "int32", shape) of every
 *                                     sk_result field and sizeof(sk_result), as compiled: Python
 *                                     checks them against its layout (kernel/result_struct.py)
 *
 * Nothing here knows the result's fields by hand: they come from the generated
 * SK_FOR_EACH_RESULT_FIELD (sk_result_layout.h, from stewart_core.results.RESULT_FIELDS).
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>

#include "stewart_kernel.h"

typedef struct {
    PyObject_HEAD
    sk_model model;
} ModelObject;

static PyTypeObject ModelType;

/* ------------------------------------------------------------------------------------------ */
/* reading n doubles from a tuple, a list, a buffer of doubles or any sequence of numbers */

static int read_doubles(PyObject *obj, double *dst, Py_ssize_t n, const char *name) {
    Py_ssize_t i, len;
    if (PyTuple_CheckExact(obj) || PyList_CheckExact(obj)) {
        PyObject **items;
        len = PySequence_Fast_GET_SIZE(obj);
        if (len != n) goto bad_len;
        items = PySequence_Fast_ITEMS(obj);
        for (i = 0; i < n; ++i) {
            PyObject *it = items[i];
            if (PyFloat_CheckExact(it)) {
                dst[i] = PyFloat_AS_DOUBLE(it);
            } else {
                dst[i] = PyFloat_AsDouble(it);
                if (dst[i] == -1.0 && PyErr_Occurred()) return -1;
            }
        }
        return 0;
    }
    if (PyObject_CheckBuffer(obj)) {
        Py_buffer view;
        if (PyObject_GetBuffer(obj, &view, PyBUF_ND | PyBUF_FORMAT) == 0) {
            int ok = view.ndim == 1 && view.itemsize == 8 && view.format != NULL && view.format[0] == 'd' &&
                     view.format[1] == '\0';
            if (ok) {
                if (view.shape[0] != n) {
                    len = view.shape[0];
                    PyBuffer_Release(&view);
                    goto bad_len;
                }
                memcpy(dst, view.buf, (size_t)n * sizeof(double));
                PyBuffer_Release(&view);
                return 0;
            }
            PyBuffer_Release(&view);
        } else {
            PyErr_Clear();
        }
    }
    {
        PyObject *seq = PySequence_Fast(obj, "not a sequence of numbers");
        if (seq == NULL) return -1;
        len = PySequence_Fast_GET_SIZE(seq);
        if (len != n) {
            Py_DECREF(seq);
            goto bad_len;
        }
        for (i = 0; i < n; ++i) {
            dst[i] = PyFloat_AsDouble(PySequence_Fast_GET_ITEM(seq, i));
            if (dst[i] == -1.0 && PyErr_Occurred()) {
                Py_DECREF(seq);
                return -1;
            }
        }
        Py_DECREF(seq);
        return 0;
    }
bad_len:
    PyErr_Format(PyExc_ValueError, "%s must have %zd components, got %zd", name, n, len);
    return -1;
}

/* a C-contiguous buffer of doubles with `rows` x `cols` elements (rows < 0: any) */
static int get_doubles(PyObject *obj, Py_buffer *view, int writable, Py_ssize_t min_bytes, const char *name) {
    if (PyObject_GetBuffer(obj, view, PyBUF_C_CONTIGUOUS | PyBUF_FORMAT | (writable ? PyBUF_WRITABLE : 0)) != 0)
        return -1;
    if (view->itemsize != 8 || view->format == NULL || !(view->format[0] == 'd' && view->format[1] == '\0')) {
        PyBuffer_Release(view);
        PyErr_Format(PyExc_TypeError, "%s must be a contiguous buffer of float64", name);
        return -1;
    }
    if (view->len < min_bytes) {
        PyBuffer_Release(view);
        PyErr_Format(PyExc_ValueError, "%s is too small (%zd bytes, need %zd)", name, view->len, min_bytes);
        return -1;
    }
    return 0;
}

/* ------------------------------------------------------------------------------------------ */
/* Model */

static int Model_init(ModelObject *self, PyObject *args, PyObject *kwds) {
    static char *kwlist[] = {"params", "variant", NULL};
    PyObject *params;
    int variant, bad;
    double flat[SK_N_PARAMS];
    char err[512];
    if (!PyArg_ParseTupleAndKeywords(args, kwds, "Oi", kwlist, &params, &variant)) return -1;
    if (read_doubles(params, flat, SK_N_PARAMS, "params") < 0) return -1;
    bad = sk_model_init(&self->model, flat, variant, err, sizeof err);
    if (bad >= 0) {
        PyErr_SetString(PyExc_ValueError, err);
        return -1;
    }
    return 0;
}

static PyObject *Model_get_params(ModelObject *self, void *closure) {
    PyObject *t = PyTuple_New(SK_N_PARAMS);
    int k;
    (void)closure;
    if (t == NULL) return NULL;
    for (k = 0; k < SK_N_PARAMS; ++k) {
        PyObject *x = PyFloat_FromDouble(self->model.params[k]);
        if (x == NULL) {
            Py_DECREF(t);
            return NULL;
        }
        PyTuple_SET_ITEM(t, k, x);
    }
    return t;
}

static PyObject *Model_get_variant(ModelObject *self, void *closure) {
    (void)closure;
    return PyLong_FromLong(self->model.variant);
}

static PyGetSetDef Model_getset[] = {
    {"params", (getter)Model_get_params, NULL, "the validated flat parameters (PARAM_SPECS order)", NULL},
    {"variant", (getter)Model_get_variant, NULL, "the variant: " SK_VARIANT_CHOICES, NULL},
    {NULL, NULL, NULL, NULL, NULL},
};

static PyTypeObject ModelType = {
    PyVarObject_HEAD_INIT(NULL, 0)
    .tp_name = "stewart_core.kernel._kernel.Model",
    .tp_basicsize = sizeof(ModelObject),
    .tp_flags = Py_TPFLAGS_DEFAULT,
    .tp_doc = "Model(params, variant): the kernel's model data (sk_model) for 174 flat parameters",
    .tp_new = PyType_GenericNew,
    .tp_init = (initproc)Model_init,
    .tp_getset = Model_getset,
};

/* ------------------------------------------------------------------------------------------ */
/* functions */

static PyObject *k_validate(PyObject *mod, PyObject *arg) {
    double flat[SK_N_PARAMS];
    char err[512];
    int bad;
    (void)mod;
    if (read_doubles(arg, flat, SK_N_PARAMS, "params") < 0) return NULL;
    bad = sk_params_validate(flat, err, sizeof err);
    return Py_BuildValue("is", bad, bad >= 0 ? err : "");
}

/* ------------------------------------------------------------------------------------------ */
/* the arguments the evaluation functions share (each checked in the order of the call's arguments,
 * so the first bad one is the one named) */

#define JAC_BYTES ((Py_ssize_t)(SK_JAC_ROWS * SK_JAC_COLS * sizeof(double)))

/* The sk_model of args[0] when the call has `want` arguments and args[0] is a Model; else NULL with
 * TypeError(usage), or TypeError(not_model) (if not NULL) when only the model is wrong. */
static const sk_model *model_arg(PyObject *const *args, Py_ssize_t nargs, Py_ssize_t want, const char *usage,
                                 const char *not_model) {
    if (nargs == want && Py_TYPE(args[0]) == &ModelType) return &((ModelObject *)args[0])->model;
    PyErr_SetString(PyExc_TypeError, nargs == want && not_model != NULL ? not_model : usage);
    return NULL;
}

/* One sample's inputs, args[1..5], into in[24]: pose [0, 6), pose_dot [6, 12), the third 6-vector
 * `third` (pose_ddot, or actuator_force, which may be None when none_ok: left unread) [12, 18),
 * f_ext [18, 21), m_ext [21, 24). */
static int read_sample(PyObject *const *args, const char *third, int none_ok, double in[24]) {
    if (read_doubles(args[1], in, 6, "pose") < 0 || read_doubles(args[2], in + 6, 6, "pose_dot") < 0 ||
        (!(none_ok && args[3] == Py_None) && read_doubles(args[3], in + 12, 6, third) < 0) ||
        read_doubles(args[4], in + 18, 3, "f_ext") < 0 || read_doubles(args[5], in + 21, 3, "m_ext") < 0)
        return -1;
    return 0;
}

/* sk_evaluate of the sample in[24] (read_sample's layout), or sk_evaluate_jacobian when jac is not NULL */
static int32_t evaluate_sample(const sk_model *model, const double in[24], sk_result *out, double *jac) {
    return jac != NULL ? sk_evaluate_jacobian(model, in, in + 6, in + 12, in + 18, in + 21, out, jac)
                       : sk_evaluate(model, in, in + 6, in + 12, in + 18, in + 21, out);
}

/* evaluate and evaluate_jacobian: one sample into out = args[6] (and its Jacobian into jac_arg if not NULL) */
static PyObject *evaluate_into(const sk_model *model, PyObject *const *args, PyObject *jac_arg) {
    double in[24];
    Py_buffer out, jac;
    int32_t status;
    if (read_sample(args, "pose_ddot", 0, in) < 0) return NULL;
    if (get_doubles(args[6], &out, 1, (Py_ssize_t)sizeof(sk_result), "out") < 0) return NULL;
    if (jac_arg != NULL && get_doubles(jac_arg, &jac, 1, JAC_BYTES, "jac") < 0) {
        PyBuffer_Release(&out);
        return NULL;
    }
    status = evaluate_sample(model, in, (sk_result *)out.buf, jac_arg != NULL ? (double *)jac.buf : NULL);
    if (jac_arg != NULL) PyBuffer_Release(&jac);
    PyBuffer_Release(&out);
    return PyLong_FromLong(status);
}

static PyObject *k_evaluate(PyObject *mod, PyObject *const *args, Py_ssize_t nargs) {
    const sk_model *model = model_arg(args, nargs, 7, "evaluate(model, pose, pose_dot, pose_ddot, f_ext, m_ext, out)",
                                      "evaluate: model must be a stewart_core.kernel._kernel.Model");
    (void)mod;
    return model == NULL ? NULL : evaluate_into(model, args, NULL);
}

static PyObject *k_evaluate_jacobian(PyObject *mod, PyObject *const *args, Py_ssize_t nargs) {
    const sk_model *model = model_arg(args, nargs, 8,
                                      "evaluate_jacobian(model, pose, pose_dot, pose_ddot, f_ext, m_ext, out, jac) "
                                      "with a stewart_core.kernel._kernel.Model", NULL);
    (void)mod;
    return model == NULL ? NULL : evaluate_into(model, args, args[7]);
}

/* The inputs and output of a batch call: args[1..5] C-contiguous doubles, names[0..2] N x 6 each
 * (names[2] may be None when none_ok: not held, its buf NULL), names[3..4] N x 3 (stride 3) or 3
 * (stride 0, one vector for every sample); out = args[6], writable, N rows of row_bytes. */
typedef struct {
    Py_buffer in[5], out;
    int held[5], held_out;
    size_t n, stride[2];
} batch_args;

static void release_batch(batch_args *b) {
    int k;
    for (k = 0; k < 5; ++k)
        if (b->held[k]) PyBuffer_Release(&b->in[k]);
    if (b->held_out) PyBuffer_Release(&b->out);
}

static int get_batch(PyObject *const *args, const char *fn, const char *const names[5], int none_ok,
                     size_t row_bytes, batch_args *b) {
    int k;
    memset(b->held, 0, sizeof b->held);
    b->held_out = 0;
    for (k = 0; k < 5; ++k) {
        if (k == 2 && none_ok && args[3] == Py_None) {
            b->in[k].buf = NULL, b->in[k].len = 0, b->in[k].obj = NULL;
            continue;
        }
        if (get_doubles(args[1 + k], &b->in[k], 0, 0, names[k]) < 0) goto fail;
        b->held[k] = 1;
    }
    b->n = (size_t)b->in[0].len / (6 * sizeof(double));
    if ((size_t)b->in[0].len != b->n * 6 * sizeof(double) || (size_t)b->in[1].len != (size_t)b->in[0].len ||
        (b->held[2] && (size_t)b->in[2].len != (size_t)b->in[0].len)) {
        PyErr_Format(PyExc_ValueError, "%s: %s, %s, %s must all be N x 6", fn, names[0], names[1], names[2]);
        goto fail;
    }
    for (k = 0; k < 2; ++k) {
        const size_t len = (size_t)b->in[3 + k].len;
        if (len == 3 * sizeof(double))
            b->stride[k] = 0;
        else if (len == b->n * 3 * sizeof(double))
            b->stride[k] = 3;
        else {
            PyErr_Format(PyExc_ValueError, "%s: %s must be N x 3 or 3", fn, names[3 + k]);
            goto fail;
        }
    }
    if (get_doubles(args[6], &b->out, 1, (Py_ssize_t)(b->n * row_bytes), "out") < 0) goto fail;
    b->held_out = 1;
    return 0;
fail:
    release_batch(b);
    return -1;
}

static const double *batch_in(const batch_args *b, int k) {
    return (const double *)b->in[k].buf;
}

/* The index of the first of n result rows (row_bytes each, an int32_t status at status_at) flagged
 * SK_STATUS_INVALID_INPUT (a NaN/inf input), or -1. */
static Py_ssize_t first_invalid(const void *rows, size_t n, size_t row_bytes, size_t status_at) {
    size_t s;
    for (s = 0; s < n; ++s) {
        int32_t status;
        memcpy(&status, (const char *)rows + s * row_bytes + status_at, sizeof status);
        if (status & SK_STATUS_INVALID_INPUT) return (Py_ssize_t)s;
    }
    return -1;
}

/* ------------------------------------------------------------------------------------------ */
/* the result fields, as the compiled sk_result has them (from the generated sk_result_layout.h;
 * exported as RESULT_FIELDS so that Python checks at import that it slices the buffer alike) */

typedef struct {
    const char *name;
    Py_ssize_t offset; /* bytes from the start of sk_result */
    int is_real;       /* double, else int32_t */
    int rank;          /* 0 scalar, 1 (rows,), 2 (rows, cols) */
    Py_ssize_t rows, cols;
} result_field;

#define RESULT_FIELD(name, is_real, rank, rows, cols) \
    {#name, (Py_ssize_t)offsetof(sk_result, name), is_real, rank, rows, cols},
static const result_field result_fields[] = {SK_FOR_EACH_RESULT_FIELD(RESULT_FIELD)};
#undef RESULT_FIELD
#define N_RESULT_FIELDS ((int)(sizeof result_fields / sizeof result_fields[0]))

/* (name, offset, "float64" | "int32", shape) for every field */
static PyObject *result_fields_tuple(void) {
    PyObject *t = PyTuple_New(N_RESULT_FIELDS);
    int k;
    if (t == NULL) return NULL;
    for (k = 0; k < N_RESULT_FIELDS; ++k) {
        const result_field *f = &result_fields[k];
        PyObject *shape = f->rank == 0   ? PyTuple_New(0)
                          : f->rank == 1 ? Py_BuildValue("(n)", f->rows)
                                         : Py_BuildValue("(nn)", f->rows, f->cols);
        PyObject *item = shape ? Py_BuildValue("(snsN)", f->name, f->offset, f->is_real ? "float64" : "int32", shape)
                               : NULL;
        if (item == NULL) {
            Py_DECREF(t);
            return NULL;
        }
        PyTuple_SET_ITEM(t, k, item);
    }
    return t;
}

/* evaluate_result(model, pose, pose_dot, pose_ddot, f_ext, m_ext) -> result or None
 * The whole single-pose path in one call: np.empty block, sk_evaluate into it, the numpy views of
 * every field and the result tuple (tuple.__new__(InverseDynamicsResult, ...)), built with the
 * objects registered by bind_result().  None when an input is NaN/inf (the caller names it).
 *
 * Each array field is ONE numpy call on the block: a field of rank 1 is the slice
 * block[offset/8 : offset/8 + rows]; a field of rank 2 is a slice of whole rows of the block
 * reshaped to (-1, cols) (the layout puts such a field at a multiple of cols doubles; the block
 * is a little longer than one sk_result so that every reshape divides it). */
static PyObject *g_empty, *g_result_type, *g_block_len;
static PyObject *g_shape[N_RESULT_FIELDS + 1]; /* g_shape[j]: (block / cols, cols) of view j >= 1 */
static int g_n_views = 1;                       /* view 0: the flat block */
static int g_view[N_RESULT_FIELDS];             /* which view field k is sliced from */
static PyObject *g_key[N_RESULT_FIELDS];        /* that slice (NULL for a scalar) */
static PyObject *g_reshape;

static int bind_layout(void) {
    Py_ssize_t block = (Py_ssize_t)((sizeof(sk_result) + sizeof(double) - 1) / sizeof(double));
    Py_ssize_t cols[N_RESULT_FIELDS + 1]; /* cols[j]: the row length of view j >= 1 */
    int k, j;
    for (k = 0; k < N_RESULT_FIELDS; ++k) /* the block: a multiple of every row length */
        while (result_fields[k].rank == 2 && block % result_fields[k].cols) ++block;
    for (k = 0; k < N_RESULT_FIELDS; ++k) {
        const result_field *f = &result_fields[k];
        const Py_ssize_t row = f->rank == 2 ? f->cols : 1, start = f->offset / (Py_ssize_t)sizeof(double);
        PyObject *a, *b;
        if (f->rank == 0) continue;
        if (!f->is_real || f->offset % (Py_ssize_t)(row * sizeof(double))) {
            PyErr_Format(PyExc_RuntimeError, "result field %s: not a double array on whole rows of %zd", f->name, row);
            return -1;
        }
        for (j = 1; j < g_n_views && cols[j] != row; ++j) {}
        if (row > 1 && j == g_n_views) {
            cols[j] = row;
            g_shape[j] = Py_BuildValue("(nn)", block / row, row);
            if (g_shape[j] == NULL) return -1;
            ++g_n_views;
        }
        g_view[k] = row > 1 ? j : 0;
        a = PyLong_FromSsize_t(start / row);
        b = PyLong_FromSsize_t(start / row + f->rows);
        g_key[k] = (a && b) ? PySlice_New(a, b, NULL) : NULL;
        Py_XDECREF(a);
        Py_XDECREF(b);
        if (g_key[k] == NULL) return -1;
    }
    g_block_len = PyLong_FromSsize_t(block);
    g_reshape = PyUnicode_InternFromString("reshape");
    return g_block_len && g_reshape ? 0 : -1;
}

static PyObject *k_bind_result(PyObject *mod, PyObject *args) {
    PyObject *empty, *result_type, *fields, *names;
    int k, same;
    (void)mod;
    if (!PyArg_ParseTuple(args, "OO!", &empty, &PyType_Type, &result_type)) return NULL;
    if (!PyType_IsSubtype((PyTypeObject *)result_type, &PyTuple_Type)) {
        PyErr_SetString(PyExc_TypeError, "bind_result: the result type must be a tuple subclass");
        return NULL;
    }
    /* the result type's fields must be sk_result's, in order (a tuple built from another table
     * would put every value under a wrong name) */
    fields = PyObject_GetAttrString(result_type, "_fields");
    names = fields ? PyTuple_New(N_RESULT_FIELDS) : NULL;
    if (names == NULL) {
        Py_XDECREF(fields);
        return NULL;
    }
    for (k = 0; k < N_RESULT_FIELDS; ++k) {
        PyObject *s = PyUnicode_FromString(result_fields[k].name);
        if (s == NULL) {
            Py_DECREF(names);
            Py_DECREF(fields);
            return NULL;
        }
        PyTuple_SET_ITEM(names, k, s);
    }
    same = PyObject_RichCompareBool(fields, names, Py_EQ);
    Py_DECREF(names);
    Py_DECREF(fields);
    if (same <= 0) {
        if (same == 0)
            PyErr_SetString(PyExc_TypeError, "bind_result: the result type's _fields are not sk_result's fields");
        return NULL;
    }
    if (g_block_len == NULL && bind_layout() < 0) return NULL;
    Py_XSETREF(g_empty, Py_NewRef(empty));
    Py_XSETREF(g_result_type, Py_NewRef(result_type));
    Py_RETURN_NONE;
}

/* The result tuple of views into `block`, whose buffer `buf` holds an sk_result (see above). */
static PyObject *result_from_block(PyObject *block, const char *buf) {
    PyObject *views[N_RESULT_FIELDS + 1] = {NULL}, *items = NULL, *packed = NULL, *res = NULL, *call[2];
    int k;
    views[0] = Py_NewRef(block);
    call[0] = block;
    for (k = 1; k < g_n_views; ++k) {
        call[1] = g_shape[k];
        views[k] = PyObject_VectorcallMethod(g_reshape, call, 2, NULL);
        if (views[k] == NULL) goto done;
    }
    items = PyTuple_New(N_RESULT_FIELDS);
    if (items == NULL) goto done;
    for (k = 0; k < N_RESULT_FIELDS; ++k) {
        const result_field *f = &result_fields[k];
        const char *at = buf + f->offset;
        PyObject *x;
        if (f->rank > 0)
            x = PyObject_GetItem(views[g_view[k]], g_key[k]);
        else if (f->is_real)
            x = PyFloat_FromDouble(*(const double *)at);
        else
            x = PyLong_FromLong(*(const int32_t *)at);
        if (x == NULL) goto done;
        PyTuple_SET_ITEM(items, k, x);
    }
    packed = PyTuple_Pack(1, items);
    if (packed != NULL) res = PyTuple_Type.tp_new((PyTypeObject *)g_result_type, packed, NULL);
done:
    Py_XDECREF(packed);
    Py_XDECREF(items);
    for (k = 0; k < g_n_views; ++k) Py_XDECREF(views[k]);
    return res;
}

/* evaluate_result and evaluate_jacobian_result: the sample (and, if jac is not NULL, its Jacobian)
 * into a fresh block, returned as the result tuple, or None for a NaN/inf input. */
static PyObject *evaluate_into_result(const sk_model *model, PyObject *const *args, Py_buffer *jac) {
    double in[24];
    Py_buffer view;
    int32_t status;
    PyObject *block, *res = NULL;
    if (read_sample(args, "pose_ddot", 0, in) < 0) return NULL;
    block = PyObject_CallOneArg(g_empty, g_block_len);
    if (block == NULL) return NULL;
    if (get_doubles(block, &view, 1, (Py_ssize_t)sizeof(sk_result), "block") < 0) {
        Py_DECREF(block);
        return NULL;
    }
    status = evaluate_sample(model, in, (sk_result *)view.buf, jac != NULL ? (double *)jac->buf : NULL);
    res = status & SK_STATUS_INVALID_INPUT ? Py_NewRef(Py_None) : result_from_block(block, (const char *)view.buf);
    PyBuffer_Release(&view);
    Py_DECREF(block);
    return res;
}

/* the model of evaluate_result / evaluate_jacobian_result (`want` arguments), NULL with TypeError(usage)
 * also before bind_result */
static const sk_model *result_model_arg(PyObject *const *args, Py_ssize_t nargs, Py_ssize_t want,
                                        const char *usage) {
    if (g_empty == NULL) {
        PyErr_SetString(PyExc_TypeError, usage);
        return NULL;
    }
    return model_arg(args, nargs, want, usage, NULL);
}

static PyObject *k_evaluate_result(PyObject *mod, PyObject *const *args, Py_ssize_t nargs) {
    const sk_model *model = result_model_arg(args, nargs, 6, "evaluate_result(model, pose, pose_dot, pose_ddot, "
                                             "f_ext, m_ext) after bind_result(numpy.empty, result_type)");
    (void)mod;
    return model == NULL ? NULL : evaluate_into_result(model, args, NULL);
}

/* evaluate_jacobian_result(model, pose, pose_dot, pose_ddot, f_ext, m_ext, jac) -> result or None:
 * evaluate_result with sk_evaluate_jacobian, the Jacobian into jac (JAC_ROWS x JAC_COLS doubles) */
static PyObject *k_evaluate_jacobian_result(PyObject *mod, PyObject *const *args, Py_ssize_t nargs) {
    const sk_model *model = result_model_arg(args, nargs, 7, "evaluate_jacobian_result(model, pose, pose_dot, "
                                             "pose_ddot, f_ext, m_ext, jac) after bind_result(numpy.empty, result_type)");
    Py_buffer jac;
    PyObject *res;
    (void)mod;
    if (model == NULL || get_doubles(args[6], &jac, 1, JAC_BYTES, "jac") < 0) return NULL;
    res = evaluate_into_result(model, args, &jac);
    PyBuffer_Release(&jac);
    return res;
}

static PyObject *k_evaluate_batch(PyObject *mod, PyObject *const *args, Py_ssize_t nargs) {
    static const char *const names[5] = {"poses", "pose_dots", "pose_ddots", "f_ext", "m_ext"};
    const sk_model *model = model_arg(args, nargs, 7,
                                      "evaluate_batch(model, poses, pose_dots, pose_ddots, f_ext, m_ext, out)",
                                      "evaluate_batch: model must be a stewart_core.kernel._kernel.Model");
    batch_args b;
    Py_ssize_t first_bad;
    (void)mod;
    if (model == NULL || get_batch(args, "evaluate_batch", names, 0, sizeof(sk_result), &b) < 0) return NULL;
    Py_BEGIN_ALLOW_THREADS;
    sk_evaluate_batch(model, b.n, batch_in(&b, 0), batch_in(&b, 1), batch_in(&b, 2), batch_in(&b, 3), b.stride[0],
                      batch_in(&b, 4), b.stride[1], (sk_result *)b.out.buf);
    Py_END_ALLOW_THREADS;
    first_bad = first_invalid(b.out.buf, b.n, sizeof(sk_result), offsetof(sk_result, status));
    release_batch(&b);
    return PyLong_FromSsize_t(first_bad);
}

/* ------------------------------------------------------------------------------------------ */
/* the forward dynamics (sk_forward.c) */

/* forward(model, pose, pose_dot, actuator_force or None, f_ext, m_ext, out) -> status
 * sk_forward_dynamics (sk_mass_matrix_bias for None) into out (FORWARD_BYTES) */
static PyObject *k_forward(PyObject *mod, PyObject *const *args, Py_ssize_t nargs) {
    double in[24];
    Py_buffer out;
    int32_t status;
    const sk_model *model = model_arg(args, nargs, 7, "forward(model, pose, pose_dot, actuator_force or None, f_ext, "
                                      "m_ext, out) with a stewart_core.kernel._kernel.Model", NULL);
    (void)mod;
    if (model == NULL || read_sample(args, "actuator_force", 1, in) < 0) return NULL;
    if (get_doubles(args[6], &out, 1, (Py_ssize_t)sizeof(sk_forward_result), "out") < 0) return NULL;
    status = args[3] == Py_None
                 ? sk_mass_matrix_bias(model, in, in + 6, in + 18, in + 21, (sk_forward_result *)out.buf)
                 : sk_forward_dynamics(model, in, in + 6, in + 12, in + 18, in + 21, (sk_forward_result *)out.buf);
    PyBuffer_Release(&out);
    return PyLong_FromLong(status);
}

/* forward_batch(model, poses, pose_dots, actuator_forces or None, f_ext, m_ext, out) -> first invalid or -1
 * N samples (C-contiguous doubles: (N, 6) x 3, (N, 3) or (3,) x 2; out N * FORWARD_BYTES); releases the GIL */
static PyObject *k_forward_batch(PyObject *mod, PyObject *const *args, Py_ssize_t nargs) {
    static const char *const names[5] = {"poses", "pose_dots", "actuator_forces", "f_ext", "m_ext"};
    const sk_model *model = model_arg(args, nargs, 7, "forward_batch(model, poses, pose_dots, actuator_forces or None, "
                                      "f_ext, m_ext, out) with a stewart_core.kernel._kernel.Model", NULL);
    batch_args b;
    Py_ssize_t first_bad;
    (void)mod;
    if (model == NULL || get_batch(args, "forward_batch", names, 1, sizeof(sk_forward_result), &b) < 0) return NULL;
    Py_BEGIN_ALLOW_THREADS;
    sk_forward_dynamics_batch(model, b.n, batch_in(&b, 0), batch_in(&b, 1), batch_in(&b, 2), batch_in(&b, 3),
                              b.stride[0], batch_in(&b, 4), b.stride[1], (sk_forward_result *)b.out.buf);
    Py_END_ALLOW_THREADS;
    first_bad = first_invalid(b.out.buf, b.n, sizeof(sk_forward_result), offsetof(sk_forward_result, status));
    release_batch(&b);
    return PyLong_FromSsize_t(first_bad);
}

static PyObject *k_version(PyObject *mod, PyObject *unused) {
    (void)mod;
    (void)unused;
    return PyUnicode_FromString(sk_version());
}

static PyMethodDef k_methods[] = {
    {"validate", (PyCFunction)k_validate, METH_O, "validate(params) -> (index, message); (-1, '') if valid"},
    {"evaluate", (PyCFunction)(void (*)(void))k_evaluate, METH_FASTCALL,
     "evaluate(model, pose, pose_dot, pose_ddot, f_ext, m_ext, out) -> status (fills out with an sk_result)"},
    {"evaluate_batch", (PyCFunction)(void (*)(void))k_evaluate_batch, METH_FASTCALL,
     "evaluate_batch(model, poses, pose_dots, pose_ddots, f_ext, m_ext, out) -> first invalid sample or -1"},
    {"evaluate_jacobian", (PyCFunction)(void (*)(void))k_evaluate_jacobian, METH_FASTCALL,
     "evaluate_jacobian(model, pose, pose_dot, pose_ddot, f_ext, m_ext, out, jac) -> status (sk_evaluate_jacobian)"},
    {"bind_result", (PyCFunction)k_bind_result, METH_VARARGS,
     "bind_result(numpy.empty, result_type): the objects evaluate_result builds its result with"},
    {"evaluate_result", (PyCFunction)(void (*)(void))k_evaluate_result, METH_FASTCALL,
     "evaluate_result(model, pose, pose_dot, pose_ddot, f_ext, m_ext) -> result_type(...) or None (NaN/inf input)"},
    {"evaluate_jacobian_result", (PyCFunction)(void (*)(void))k_evaluate_jacobian_result, METH_FASTCALL,
     "evaluate_jacobian_result(model, pose, pose_dot, pose_ddot, f_ext, m_ext, jac) -> result_type(...) or None"},
    {"forward", (PyCFunction)(void (*)(void))k_forward, METH_FASTCALL,
     "forward(model, pose, pose_dot, actuator_force or None, f_ext, m_ext, out) -> status (sk_forward_dynamics)"},
    {"forward_batch", (PyCFunction)(void (*)(void))k_forward_batch, METH_FASTCALL,
     "forward_batch(model, poses, pose_dots, actuator_forces or None, f_ext, m_ext, out) -> first invalid or -1"},
    {"version", (PyCFunction)k_version, METH_NOARGS, "the kernel's version string"},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef k_module = {
    PyModuleDef_HEAD_INIT, "_kernel", "CPython binding of the stewart_core C kernel (see _kernelmodule.c)", -1,
    k_methods, NULL, NULL, NULL, NULL,
};

PyMODINIT_FUNC PyInit__kernel(void) {
    PyObject *m, *names;
    int k;
    if (PyType_Ready(&ModelType) < 0) return NULL;
    m = PyModule_Create(&k_module);
    if (m == NULL) return NULL;
    Py_INCREF(&ModelType);
    if (PyModule_AddObject(m, "Model", (PyObject *)&ModelType) < 0) goto fail;
    names = PyTuple_New(SK_N_PARAMS);
    if (names == NULL) goto fail;
    for (k = 0; k < SK_N_PARAMS; ++k) {
        PyObject *s = PyUnicode_FromString(sk_param_names[k]);
        if (s == NULL) {
            Py_DECREF(names);
            goto fail;
        }
        PyTuple_SET_ITEM(names, k, s);
    }
    if (PyModule_AddObject(m, "PARAM_NAMES", names) < 0) goto fail;
    names = result_fields_tuple();
    if (names == NULL || PyModule_AddObject(m, "RESULT_FIELDS", names) < 0) {
        Py_XDECREF(names);
        goto fail;
    }
    if (PyModule_AddIntConstant(m, "N_PARAMS", SK_N_PARAMS) < 0 ||
        PyModule_AddIntConstant(m, "RESULT_BYTES", (long)sizeof(sk_result)) < 0 ||
        PyModule_AddIntConstant(m, "JAC_ROWS", SK_JAC_ROWS) < 0 || PyModule_AddIntConstant(m, "JAC_COLS", SK_JAC_COLS) < 0 ||
        PyModule_AddIntConstant(m, "FORWARD_BYTES", (long)sizeof(sk_forward_result)) < 0 ||
        PyModule_AddObject(m, "FORWARD_OFFSETS",
                           Py_BuildValue("(nnnnn)", (Py_ssize_t)offsetof(sk_forward_result, pose_ddot),
                                         (Py_ssize_t)offsetof(sk_forward_result, mass_matrix),
                                         (Py_ssize_t)offsetof(sk_forward_result, bias_force_N),
                                         (Py_ssize_t)offsetof(sk_forward_result, mass_matrix_cond),
                                         (Py_ssize_t)offsetof(sk_forward_result, status))) < 0)
        goto fail;
    return m;
fail:
    Py_DECREF(m);
    return NULL;
}
