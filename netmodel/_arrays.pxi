# The arguments of netmodel._events' kernels: NumPy arrays taken by their data pointers.
#
# A typed memoryview argument costs a buffer request to NumPy and the parsing of its format
# string at every call (0.14 us an argument on a fresh view in a loop of calls here, more
# inside a run, where that code is cold); the per-event kernels take a hundred arrays an
# event. These helpers check what the memoryview did (an ndarray, its element type, C
# order, its dimensions, writable where written) and hand the kernel the data pointer and
# the lengths; a boolean array passes where uint8 is asked (the same bytes, 0 or 1), so
# the callers need no .view(np.uint8). A wrong argument raises ValueError naming it.

cimport numpy as cnp

cnp.import_array()


cdef inline cnp.ndarray _checked(object value, int typenum, int ndim, bint writable,
                                 const char *name):
    """``value`` as an ndarray of ``typenum`` (NPY_UINT8 takes NPY_BOOL too), ``ndim``
    dimensions, C-contiguous, writable if ``writable``; else ValueError naming ``name``."""
    cdef cnp.ndarray array
    cdef int kind
    if not cnp.PyArray_Check(value):
        raise ValueError(f"{name.decode()}: a NumPy array is needed, got {type(value).__name__}")
    array = <cnp.ndarray>value
    kind = cnp.PyArray_TYPE(array)
    if not (kind == typenum or cnp.PyArray_EquivTypenums(kind, typenum)
            or (typenum == cnp.NPY_UINT8 and kind == cnp.NPY_BOOL)):
        raise ValueError(f"{name.decode()}: an array of {cnp.PyArray_DescrFromType(typenum)} "
                         f"is needed, got {value.dtype}")
    if cnp.PyArray_NDIM(array) != ndim or not cnp.PyArray_IS_C_CONTIGUOUS(array):
        raise ValueError(f"{name.decode()}: a C-contiguous {ndim}-D array is needed, got "
                         f"shape {value.shape}")
    if writable and not cnp.PyArray_ISWRITEABLE(array):
        raise ValueError(f"{name.decode()}: a writable array is needed")
    return array


cdef inline const double *_f64(object value, const char *name) except? NULL:
    """The data of a 1-D float64 array (read)."""
    return <const double *>cnp.PyArray_DATA(_checked(value, cnp.NPY_FLOAT64, 1, False, name))


cdef inline double *_f64_out(object value, const char *name) except? NULL:
    """The data of a 1-D float64 array (written)."""
    return <double *>cnp.PyArray_DATA(_checked(value, cnp.NPY_FLOAT64, 1, True, name))


cdef inline const int64_t *_i64(object value, const char *name) except? NULL:
    """The data of a 1-D int64 array (read)."""
    return <const int64_t *>cnp.PyArray_DATA(_checked(value, cnp.NPY_INT64, 1, False, name))


cdef inline int64_t *_i64_out(object value, const char *name) except? NULL:
    """The data of a 1-D int64 array (written)."""
    return <int64_t *>cnp.PyArray_DATA(_checked(value, cnp.NPY_INT64, 1, True, name))


cdef inline const int32_t *_i32(object value, const char *name) except? NULL:
    """The data of a 1-D int32 array (read)."""
    return <const int32_t *>cnp.PyArray_DATA(_checked(value, cnp.NPY_INT32, 1, False, name))


cdef inline int32_t *_i32_out(object value, const char *name) except? NULL:
    """The data of a 1-D int32 array (written)."""
    return <int32_t *>cnp.PyArray_DATA(_checked(value, cnp.NPY_INT32, 1, True, name))


cdef inline const uint8_t *_u8(object value, const char *name) except? NULL:
    """The data of a 1-D uint8 or bool array (read)."""
    return <const uint8_t *>cnp.PyArray_DATA(_checked(value, cnp.NPY_UINT8, 1, False, name))


cdef inline uint8_t *_u8_out(object value, const char *name) except? NULL:
    """The data of a 1-D uint8 or bool array (written)."""
    return <uint8_t *>cnp.PyArray_DATA(_checked(value, cnp.NPY_UINT8, 1, True, name))


cdef inline void *_matrix(object value, int typenum, bint writable, const char *name,
                          Py_ssize_t *rows, Py_ssize_t *cols) except? NULL:
    """The data of a C-contiguous 2-D array of ``typenum`` and its shape."""
    cdef cnp.ndarray array = _checked(value, typenum, 2, writable, name)
    rows[0] = cnp.PyArray_DIM(array, 0)
    cols[0] = cnp.PyArray_DIM(array, 1)
    return cnp.PyArray_DATA(array)


cdef inline Py_ssize_t _n(object value) noexcept:
    """The length of a 1-D array that one of the helpers above has checked."""
    return cnp.PyArray_DIM(<cnp.ndarray>value, 0)
