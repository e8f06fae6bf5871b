/* The extension module sandreg._lib: an empty Python module whose shared object holds the
 * native kernels, which sandreg/_native.py calls through ctypes. */
#define PY_SSIZE_T_CLEAN
#include <Python.h>

#include <stdlib.h>

/* Memory the kernels hand back (variable-length outputs) is released through this. */
#if defined(_WIN32)
__declspec(dllexport)
#else
__attribute__((visibility("default")))
#endif
void sr_free(void *p) { free(p); }

static struct PyModuleDef lib_module = {
    PyModuleDef_HEAD_INIT, "_lib",
    "sandreg's native kernels (called through ctypes by sandreg._native).", -1, NULL, NULL,
    NULL, NULL, NULL,
};

PyMODINIT_FUNC PyInit__lib(void) { return PyModule_Create(&lib_module); }
