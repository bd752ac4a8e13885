/* pipelines._pbpack: the last step of pbwire's encoding, one message (bytes object) per row.
 *
 * pbwire lays a group of fixed-layout protobuf messages out as a template row (the bytes that are
 * the same in every message) and blocks of per-row values (n rows of w bytes each, at a fixed
 * offset in the row).  numpy can assemble them into an (n, width) matrix, but then the matrix is
 * copied once more into one bytes object and sliced into n more: three passes over the data and
 * n + 1 allocations.  pack() writes each message straight into its own bytes object: the template,
 * then each block's row.  The result is the same bytes (tests/test_pipeline_encoding.py compares
 * it with the numpy matrix); the encoding of a step's MCAP messages takes half the time.
 *
 * pack(template: bytes, n: int, blocks: sequence of (offset, width, buffer)) -> list[bytes]
 *   each buffer C-contiguous, holding n rows of `width` bytes; offset + width <= len(template).
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <string.h>

typedef struct {
    Py_ssize_t offset, width;
    Py_buffer view;
} Block;

static void release_blocks(Block *blocks, Py_ssize_t n_held) {
    for (Py_ssize_t i = 0; i < n_held; i++) PyBuffer_Release(&blocks[i].view);
    PyMem_Free(blocks);
}

static PyObject *pack(PyObject *self, PyObject *args) {
    (void)self;
    Py_buffer tmpl;
    Py_ssize_t n_rows;
    PyObject *block_args;
    if (!PyArg_ParseTuple(args, "y*nO:pack", &tmpl, &n_rows, &block_args)) return NULL;
    PyObject *out = NULL, *seq = PySequence_Fast(block_args, "pack: blocks must be a sequence");
    Block *blocks = NULL;
    Py_ssize_t n_blocks = 0, n_held = 0;
    if (seq == NULL) goto done;
    if (n_rows < 0) {
        PyErr_Format(PyExc_ValueError, "pack: n = %zd rows", n_rows);
        goto done;
    }
    n_blocks = PySequence_Fast_GET_SIZE(seq);
    blocks = PyMem_Calloc((size_t)(n_blocks > 0 ? n_blocks : 1), sizeof(Block));
    if (blocks == NULL) {
        PyErr_NoMemory();
        goto done;
    }
    for (Py_ssize_t i = 0; i < n_blocks; i++) {
        Block *b = &blocks[i];
        PyObject *data;
        if (!PyArg_ParseTuple(PySequence_Fast_GET_ITEM(seq, i), "nnO:pack block", &b->offset, &b->width, &data))
            goto done;
        if (PyObject_GetBuffer(data, &b->view, PyBUF_C_CONTIGUOUS) < 0) goto done;
        n_held = i + 1;
        if (b->offset < 0 || b->width < 0 || b->offset + b->width > tmpl.len) {
            PyErr_Format(PyExc_ValueError, "pack: block %zd at offset %zd, width %zd, outside a row of %zd bytes",
                         i, b->offset, b->width, tmpl.len);
            goto done;
        }
        if (b->width > 0 && b->view.len != n_rows * b->width) {
            PyErr_Format(PyExc_ValueError, "pack: block %zd holds %zd bytes, not %zd rows of %zd",
                         i, b->view.len, n_rows, b->width);
            goto done;
        }
    }
    out = PyList_New(n_rows);
    if (out == NULL) goto done;
    for (Py_ssize_t r = 0; r < n_rows; r++) {
        PyObject *msg = PyBytes_FromStringAndSize(NULL, tmpl.len);
        if (msg == NULL) {
            Py_CLEAR(out);
            goto done;
        }
        char *row = PyBytes_AS_STRING(msg);
        memcpy(row, tmpl.buf, (size_t)tmpl.len);
        for (Py_ssize_t i = 0; i < n_blocks; i++)
            memcpy(row + blocks[i].offset, (const char *)blocks[i].view.buf + r * blocks[i].width,
                   (size_t)blocks[i].width);
        PyList_SET_ITEM(out, r, msg);
    }
done:
    if (blocks != NULL) release_blocks(blocks, n_held);
    Py_XDECREF(seq);
    PyBuffer_Release(&tmpl);
    return out;
}

static PyMethodDef methods[] = {
    {"pack", pack, METH_VARARGS,
     "pack(template, n, blocks) -> list of n bytes: the template with each (offset, width, buffer) block's row "
     "copied in"},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_pbpack", "pbwire's message packing in C", -1, methods,
                                    NULL, NULL, NULL, NULL};

PyMODINIT_FUNC PyInit__pbpack(void) { return PyModule_Create(&module); }
