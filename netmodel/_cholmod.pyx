# cython: language_level=3, boundscheck=False, wraparound=False, cdivision=True
# cython: initializedcheck=False
"""CHOLMOD's simplicial Cholesky factor, called from C (optional; built by ``pip install``
where CHOLMOD's headers are found).

The kept vapour factor (:class:`netmodel.vapour.IncrementalVapour`) is factorised with
CHOLMOD's ``natural`` ordering and no postorder, simplicial LDL': the calls and the
parameters scikit-sparse's ``cholesky(A, mode="simplicial", ordering_method="natural")``
makes (one cholmod_common per factor, print level 0), so the factor and every solve
with it are the same numbers bit for bit (tested against scikit-sparse). The kept
order's renewals take CHOLMOD's fill-reducing order (:func:`fill_reducing_order`, as
scikit-sparse's ``analyze(A, mode="simplicial").P()``), and ``analyse(..., reorder=True)``
factorises in that order where scikit-sparse is not installed. What this module adds is
where the work can run:

- the symbolic analysis needs only the matrix's pattern, which is known as soon as an
  event has chosen its pore, before the grains have moved the radii; ``analyse(...,
  background=True)`` hands it to a worker thread of the module's (one POSIX thread,
  started at the first such call, outside Python; a task that finds it busy runs on the
  caller's thread), and :meth:`Factor.factorise` waits for it. On two cores the analysis
  of an exact deformable event then overlaps the event's curvatures and mechanics;
- the arrays are handed over without SciPy's matrix object or a Python-level check.
"""

import numpy as np

from libc.stdint cimport int32_t, int64_t
from libc.string cimport memcpy
from libc.math cimport isfinite

cdef extern from "cholmod.h" nogil:
    int CHOLMOD_NATURAL, CHOLMOD_SIMPLICIAL, CHOLMOD_INT, CHOLMOD_PATTERN, CHOLMOD_REAL
    int CHOLMOD_DOUBLE, CHOLMOD_A, CHOLMOD_OK, CHOLMOD_NOT_POSDEF

    ctypedef struct cholmod_method_struct:
        int ordering

    ctypedef struct cholmod_common:
        int supernodal
        int nmethods
        int postorder
        int print_ "print"
        int status
        cholmod_method_struct method[10]

    ctypedef struct cholmod_sparse:
        size_t nrow, ncol, nzmax
        void *p
        void *i
        void *nz
        void *x
        void *z
        int stype, itype, xtype, dtype, sorted, packed

    ctypedef struct cholmod_factor:
        size_t n, minor
        void *Perm

    ctypedef struct cholmod_dense:
        size_t nrow, ncol, nzmax, d
        void *x
        void *z
        int xtype, dtype

    int cholmod_start(cholmod_common *)
    int cholmod_finish(cholmod_common *)
    cholmod_factor *cholmod_analyze(cholmod_sparse *, cholmod_common *)
    int cholmod_factorize_p(cholmod_sparse *, double *, int *, size_t, cholmod_factor *,
                            cholmod_common *)
    cholmod_dense *cholmod_solve(int, cholmod_factor *, cholmod_dense *, cholmod_common *)
    int cholmod_free_factor(cholmod_factor **, cholmod_common *)
    int cholmod_free_dense(cholmod_dense **, cholmod_common *)

cdef extern from *:
    """
    /* One worker thread for the analyses an event begins ahead (netmodel._cholmod): a task is
       handed over in a single slot and its caller waits for it later; a task that finds
       the worker busy (or no worker) runs on the caller's thread. After a fork the child
       starts its own worker, and a task handed to the parent's is run again by its
       waiter (nothing of it was done in the child). */
    #include <pthread.h>
    typedef void (*nm_work)(void *);
    typedef struct { nm_work work; void *arg; int done; unsigned long generation; } nm_task;
    static pthread_mutex_t nm_lock = PTHREAD_MUTEX_INITIALIZER;
    static pthread_cond_t nm_wake = PTHREAD_COND_INITIALIZER;
    static pthread_cond_t nm_finished = PTHREAD_COND_INITIALIZER;
    static nm_task *nm_slot = NULL;
    static int nm_busy = 0, nm_started = 0, nm_atfork = 0;
    static unsigned long nm_generation = 0;

    static void *nm_worker(void *unused) {
        (void)unused;
        pthread_mutex_lock(&nm_lock);
        for (;;) {
            while (nm_slot == NULL) pthread_cond_wait(&nm_wake, &nm_lock);
            nm_task *task = nm_slot;
            nm_slot = NULL;
            nm_busy = 1;
            pthread_mutex_unlock(&nm_lock);
            task->work(task->arg);
            pthread_mutex_lock(&nm_lock);
            task->done = 1;
            nm_busy = 0;
            pthread_cond_broadcast(&nm_finished);
        }
        return NULL;
    }

    static void nm_child(void) {
        pthread_mutex_init(&nm_lock, NULL);
        pthread_cond_init(&nm_wake, NULL);
        pthread_cond_init(&nm_finished, NULL);
        nm_slot = NULL;
        nm_busy = nm_started = 0;
        nm_generation++;
    }

    /* 1: handed to the worker; 0: the caller is to run it (worker busy, or none) */
    static int nm_submit(nm_task *task) {
        int handed = 0;
        task->done = 0;
        pthread_mutex_lock(&nm_lock);
        task->generation = nm_generation;
        if (!nm_started) {
            pthread_t thread;
            pthread_attr_t attr;
            pthread_attr_init(&attr);
            pthread_attr_setdetachstate(&attr, PTHREAD_CREATE_DETACHED);
            if (!nm_atfork) nm_atfork = pthread_atfork(NULL, NULL, nm_child) == 0;
            if (nm_atfork && pthread_create(&thread, &attr, nm_worker, NULL) == 0)
                nm_started = 1;
            pthread_attr_destroy(&attr);
        }
        if (nm_started && !nm_busy && nm_slot == NULL) {
            nm_slot = task;
            handed = 1;
            pthread_cond_signal(&nm_wake);
        }
        pthread_mutex_unlock(&nm_lock);
        return handed;
    }

    static void nm_wait(nm_task *task) {
        pthread_mutex_lock(&nm_lock);
        int lost = task->generation != nm_generation;
        while (!lost && !task->done) pthread_cond_wait(&nm_finished, &nm_lock);
        pthread_mutex_unlock(&nm_lock);
        if (lost && !task->done) task->work(task->arg);
        task->done = 1;
    }
    """
    ctypedef void (*nm_work)(void *) noexcept nogil
    ctypedef struct nm_task:
        nm_work work
        void *arg
    int nm_submit(nm_task *) nogil
    void nm_wait(nm_task *) nogil


class CholmodFailure(RuntimeError):
    """The matrix could not be factorised (not positive definite, or out of memory); the
    message says which."""


class NonFinite(CholmodFailure):
    """The matrix's values hold an infinity or a NaN (nothing was factorised)."""


ctypedef struct _Job:  # what the analysis thread reads and writes (no Python objects)
    cholmod_sparse *A
    cholmod_common *c
    cholmod_factor *L


cdef void _analyse_job(void *arg) noexcept nogil:
    cdef _Job *job = <_Job *>arg
    job.L = cholmod_analyze(job.A, job.c)


cdef class Factor:
    """L D L' of a symmetric positive definite matrix given by the CSC arrays of its lower
    triangle (rows sorted in each column, 32-bit indices), in its given order.

    Made by :func:`analyse`; :meth:`factorise` gives it its values, after which
    :meth:`solve` solves with it."""

    cdef cholmod_common c
    cdef cholmod_sparse A
    cdef cholmod_factor *L
    cdef nm_task task
    cdef _Job job
    cdef bint running, factorised
    cdef object indptr, indices  # the pattern's arrays, kept alive while the factor is

    def __cinit__(self):
        cholmod_start(&self.c)
        self.c.print_ = 0
        self.c.supernodal = CHOLMOD_SIMPLICIAL
        self.c.nmethods = 1
        self.c.method[0].ordering = CHOLMOD_NATURAL
        self.c.postorder = 0
        self.L = NULL
        self.running = self.factorised = False

    def __dealloc__(self):
        if self.running:
            with nogil:
                nm_wait(&self.task)
            self.L = self.job.L
        if self.L != NULL:
            cholmod_free_factor(&self.L, &self.c)
        cholmod_finish(&self.c)

    cdef void _wait(self) noexcept:
        if self.running:
            with nogil:
                nm_wait(&self.task)
            self.L = self.job.L
            self.running = False

    def factorise(self, const double[::1] data):
        """Give the factor the matrix's values ``data`` (one per stored entry of the
        pattern) and factorise it, waiting for a background analysis first. Raises
        :class:`CholmodFailure` for non-finite values or a matrix that is not positive
        definite."""
        cdef Py_ssize_t k, nnz = self.A.nzmax
        cdef int ok
        cdef double beta[2]
        self._wait()
        if self.L == NULL:
            raise CholmodFailure("the symbolic analysis failed (out of memory?)")
        if data.shape[0] != nnz:
            raise ValueError(f"factorise: {data.shape[0]} values for {nnz} entries")
        for k in range(nnz):
            if not isfinite(data[k]):
                raise NonFinite("the matrix holds non-finite values")
        beta[0] = beta[1] = 0.0
        self.A.x = <void *>&data[0] if nnz else NULL
        self.A.xtype = CHOLMOD_REAL
        with nogil:
            ok = cholmod_factorize_p(&self.A, beta, NULL, 0, self.L, &self.c)
        self.A.x = NULL
        self.A.xtype = CHOLMOD_PATTERN
        if self.c.status == CHOLMOD_NOT_POSDEF or self.L.minor < self.L.n:
            raise CholmodFailure(f"not positive definite (column {self.L.minor})")
        if not ok or self.c.status < CHOLMOD_OK:
            raise CholmodFailure(f"CHOLMOD status {self.c.status}")
        self.factorised = True

    def __call__(self, b):
        """:meth:`solve` (as scikit-sparse's factor is called)."""
        return self.solve(b)

    def solve(self, b):
        """x with A x = b for a vector (n,) or a matrix (n, k) of right-hand sides."""
        cdef cholmod_dense B
        cdef cholmod_dense *X
        if not self.factorised:
            raise RuntimeError("solve before factorise")
        rhs = np.asfortranarray(b, dtype=np.float64)
        vector = rhs.ndim == 1
        if vector:
            rhs = rhs[:, None]
        if rhs.shape[0] != self.A.ncol:
            raise ValueError(f"solve: {rhs.shape[0]} rows for order {self.A.ncol}")
        cdef double[::1, :] view = rhs
        out = np.empty((rhs.shape[0], rhs.shape[1]), order="F")
        cdef double[::1, :] result = out
        B.nrow = B.d = rhs.shape[0]
        B.ncol = rhs.shape[1]
        B.nzmax = B.nrow * B.ncol
        B.x = <void *>&view[0, 0] if B.nzmax else NULL
        B.z = NULL
        B.xtype = CHOLMOD_REAL
        B.dtype = CHOLMOD_DOUBLE
        with nogil:
            X = cholmod_solve(CHOLMOD_A, self.L, &B, &self.c)
        if X == NULL:
            raise CholmodFailure(f"CHOLMOD solve failed (status {self.c.status})")
        if B.nzmax:
            memcpy(&result[0, 0], X.x, B.nzmax * sizeof(double))
        cholmod_free_dense(&X, &self.c)
        return out[:, 0] if vector else out


cdef void _pattern(cholmod_sparse *A, const int32_t[::1] indptr, const int32_t[::1] indices,
                   Py_ssize_t n) noexcept:
    """``A``: a view of the n x n symmetric pattern (lower triangle read, CSC, 32-bit,
    rows sorted, no values yet), as scikit-sparse hands a matrix to CHOLMOD."""
    A.nrow = A.ncol = n
    A.nzmax = indptr[n]
    A.p = <void *>&indptr[0]
    A.i = <void *>&indices[0] if indices.shape[0] else NULL
    A.nz = NULL
    A.x = A.z = NULL
    A.stype = -1
    A.itype = CHOLMOD_INT
    A.xtype = CHOLMOD_PATTERN
    A.dtype = CHOLMOD_DOUBLE
    A.sorted = 1
    A.packed = 1


def analyse(const int32_t[::1] indptr, const int32_t[::1] indices, Py_ssize_t n,
            bint background=False, bint reorder=False) -> Factor:
    """The symbolic analysis of the n x n pattern (lower triangle, CSC, rows sorted) in
    its given order (``reorder``: in CHOLMOD's fill-reducing order instead, as
    :func:`fill_reducing_order`; the solves undo it), on a thread of its own when
    ``background`` (then :meth:`Factor.factorise` waits for it). The arrays must not
    change until then."""
    cdef Factor f = Factor()
    if indptr.shape[0] != n + 1 or indptr[0] != 0 or indptr[n] > indices.shape[0]:
        raise ValueError("analyse: inconsistent CSC arrays")
    if reorder:  # scikit-sparse's ordering_method="default"
        f.c.nmethods = 0
        f.c.postorder = 1
    f.indptr, f.indices = indptr, indices  # kept alive with the factor
    _pattern(&f.A, indptr, indices, n)
    f.job.A, f.job.c, f.job.L = &f.A, &f.c, NULL
    f.task.work, f.task.arg = _analyse_job, <void *>&f.job
    if background and nm_submit(&f.task):
        f.running = True
        return f
    with nogil:
        f.L = cholmod_analyze(&f.A, &f.c)
    return f


def fill_reducing_order(const int32_t[::1] indptr, const int32_t[::1] indices,
                        Py_ssize_t n) -> np.ndarray:
    """The elimination order CHOLMOD's analysis picks for the n x n symmetric pattern
    (lower triangle read, CSC, rows sorted): its default strategy (AMD, and the other
    methods it tries where AMD's fill is poor), followed by a postorder, as
    scikit-sparse's ``analyze(A, mode="simplicial").P()`` gives it (tested to be the same
    order). int64, a permutation of range(n)."""
    cdef cholmod_common c
    cdef cholmod_sparse A
    cdef cholmod_factor *L
    cdef Py_ssize_t k
    if indptr.shape[0] != n + 1 or indptr[0] != 0 or indptr[n] > indices.shape[0]:
        raise ValueError("fill_reducing_order: inconsistent CSC arrays")
    cholmod_start(&c)
    c.print_ = 0
    c.supernodal = CHOLMOD_SIMPLICIAL
    c.nmethods = 0
    c.postorder = 1
    _pattern(&A, indptr, indices, n)
    with nogil:
        L = cholmod_analyze(&A, &c)
    if L == NULL:
        cholmod_finish(&c)
        raise CholmodFailure(f"CHOLMOD analysis failed (status {c.status})")
    order = np.empty(n, dtype=np.int64)
    cdef int64_t[::1] out = order
    cdef int *perm = <int *>L.Perm
    for k in range(n):
        out[k] = perm[k]
    cholmod_free_factor(&L, &c)
    cholmod_finish(&c)
    return order
