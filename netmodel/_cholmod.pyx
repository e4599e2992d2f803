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
- the arrays are handed over without SciPy's matrix object or a Python-level check;
- :meth:`Factor.unit_solve`: the low-rank update's solves of unit vectors, A^-1 e_j, are
  read at a few rows only (the update's unknowns and the kept factor's fronts); it
  computes them there only, in CHOLMOD's own arithmetic (the same numbers bit for bit,
  tested), with the terms that are zero or not read left out; :meth:`Factor.solve_tail`
  solves a right-hand side with leading zeros (psi0's) from its first nonzero on.
"""

import numpy as np

from libc.stdint cimport int8_t, int32_t, int64_t, uint8_t
from libc.stdlib cimport calloc, free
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
        void *p
        void *i
        void *x
        void *nz
        int ordering, is_ll, is_super, xtype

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


#: right-hand sides of one :meth:`Factor.unit_solve` at most
UNIT_SOLVES = 3
cdef enum:
    _UNITS = 3


ctypedef struct _Reach:
    # What Factor.unit_solve needs of the factor's pattern, and its workspace (n columns).
    # CHOLMOD's simplicial solves take the columns of L one at a time or as a chain of two
    # or three (a column whose pattern is the next one's plus itself), found greedily from
    # column 0 up in the forward solve and from column n - 1 down in the backward one; the
    # same groups here make every entry the same sum in the same order.
    Py_ssize_t n
    int32_t *parent  # the elimination tree: L's first off-diagonal row of each column, or -1
    int32_t *fhead  # per column, the first column of its forward group
    int8_t *fsize  # per first column of a forward group, its size (1 to 3)
    int32_t *btop  # per column, the last column of its backward group
    int8_t *bsize  # per last column of a backward group, its size (1 to 3)
    uint8_t *closure  # rows the solves give: those asked for and their ancestors
    uint8_t *active  # per backward group (at its last column): it holds a row of closure
    int32_t *tops  # the active backward groups' last columns, descending (ntops of them)
    Py_ssize_t ntops
    bint dirty  # closure grew since tops was listed
    int32_t *heads  # the forward groups of the last solve, ascending (nheads of them)
    Py_ssize_t nheads
    int32_t *path  # scratch: the groups of one column's path to the root, ascending
    int32_t *merged  # scratch: the union of the paths' groups so far
    double *X  # the right-hand sides and solutions, row form: X[3 j + c]
    int *Lp  # L's arrays (simplicial: column pointers, rows, values, entries per column)
    int *Li
    double *Lx
    int *Lnz


cdef inline Py_ssize_t _forward_size(int *Lp, int *Li, int *Lnz, Py_ssize_t j) noexcept nogil:
    """The size (1 to 3) of the forward group CHOLMOD's simplicial solve starts at column j:
    a chain of columns each the next one's pattern plus itself (CHOLMOD's test, taken
    greedily from column 0 up)."""
    cdef Py_ssize_t p = Lp[j], lnz = Lnz[j]
    if lnz < 4 or lnz != Lnz[j + 1] + 1 or Li[p + 1] != j + 1:
        return 1
    if lnz != Lnz[j + 2] + 2 or Li[p + 2] != j + 2:
        return 2
    return 3


cdef inline Py_ssize_t _backward_size(int *Lp, int *Li, int *Lnz, Py_ssize_t j) noexcept nogil:
    """The size (1 to 3) of the backward group that ends at column j (taken greedily from
    column n - 1 down)."""
    cdef Py_ssize_t lnz = Lnz[j]
    if j < 4 or lnz != Lnz[j - 1] - 1 or Li[Lp[j - 1] + 1] != j:
        return 1
    if lnz != Lnz[j - 2] - 2 or Li[Lp[j - 2] + 2] != j:
        return 2
    return 3


cdef inline void _forward_group(int *Lp, int *Li, double *Lx, int *Lnz, double *X,
                                Py_ssize_t stride, Py_ssize_t j, Py_ssize_t s) noexcept nogil:
    """L y = b on the forward group of ``s`` columns from column j, for the right-hand
    side X[stride * row] (unit L): CHOLMOD's arithmetic, term by term."""
    cdef Py_ssize_t p = Lp[j], lnz = Lnz[j], q, w, k
    cdef double y0 = X[stride * j], y1, y2
    if s == 1:
        for k in range(p + 1, p + lnz):
            X[stride * Li[k]] -= Lx[k] * y0
    elif s == 2:
        q = Lp[j + 1]
        y1 = X[stride * (j + 1)] - Lx[p + 1] * y0
        X[stride * (j + 1)] = y1
        for k in range(2, lnz):
            X[stride * Li[p + k]] -= Lx[p + k] * y0 + Lx[q + k - 1] * y1
    else:
        q, w = Lp[j + 1], Lp[j + 2]  # w: CHOLMOD's r
        y1 = X[stride * (j + 1)] - Lx[p + 1] * y0
        y2 = X[stride * (j + 2)] - Lx[p + 2] * y0 - Lx[q + 1] * y1
        X[stride * (j + 1)] = y1
        X[stride * (j + 2)] = y2
        for k in range(3, lnz):
            X[stride * Li[p + k]] -= Lx[p + k] * y0 + Lx[q + k - 1] * y1 + Lx[w + k - 2] * y2


cdef inline void _backward_group(int *Lp, int *Li, double *Lx, int *Lnz, double *X,
                                 Py_ssize_t stride, Py_ssize_t j, Py_ssize_t s) noexcept nogil:
    """D L' x = y on the backward group of ``s`` columns ending at column j, for the
    right-hand side X[stride * row]: CHOLMOD's arithmetic, term by term."""
    cdef Py_ssize_t p = Lp[j], lnz = Lnz[j], q, w, k, i
    cdef double y0 = X[stride * j] / Lx[p], y1, y2, t0, t1, t2
    if s == 1:
        for k in range(p + 1, p + lnz):
            y0 -= Lx[k] * X[stride * Li[k]]
    elif s == 2:
        q = Lp[j - 1]
        t0 = Lx[q + 1]
        y1 = X[stride * (j - 1)] / Lx[q]
        for k in range(1, lnz):
            i = stride * Li[p + k]
            y0 -= Lx[p + k] * X[i]
            y1 -= Lx[q + k + 1] * X[i]
        y1 -= t0 * y0
        X[stride * (j - 1)] = y1
    else:
        q, w = Lp[j - 1], Lp[j - 2]
        t0, t1, t2 = Lx[q + 1], Lx[w + 1], Lx[w + 2]
        y1 = X[stride * (j - 1)] / Lx[q]
        y2 = X[stride * (j - 2)] / Lx[w]
        for k in range(1, lnz):
            i = stride * Li[p + k]
            y0 -= Lx[p + k] * X[i]
            y1 -= Lx[q + k + 1] * X[i]
            y2 -= Lx[w + k + 2] * X[i]
        y1 -= t0 * y0
        y2 -= t2 * y0 + t1 * y1
        X[stride * (j - 2)] = y2
        X[stride * (j - 1)] = y1
    X[stride * j] = y0


cdef void _free_reach(_Reach *r) noexcept:
    if r != NULL:
        free(r.parent); free(r.fhead); free(r.fsize); free(r.btop); free(r.bsize)
        free(r.closure); free(r.active); free(r.tops); free(r.heads); free(r.path)
        free(r.merged)
        free(r)


cdef _Reach *_new_reach(cholmod_factor *L, double *X) noexcept:
    """The groups and the elimination tree of simplicial ``L`` (rows sorted in each
    column, the diagonal first), and an empty closure; NULL where out of memory."""
    cdef Py_ssize_t n = L.n, j, t, p, lnz, s
    cdef int *Lp = <int *>L.p
    cdef int *Li = <int *>L.i
    cdef int *Lnz = <int *>L.nz
    cdef _Reach *r = <_Reach *>calloc(1, sizeof(_Reach))
    if r == NULL:
        return NULL
    r.n, r.X = n, X
    r.Lp, r.Li, r.Lx, r.Lnz = Lp, Li, <double *>L.x, Lnz
    r.parent = <int32_t *>calloc(n + 1, sizeof(int32_t))
    r.fhead = <int32_t *>calloc(n + 1, sizeof(int32_t))
    r.fsize = <int8_t *>calloc(n + 1, sizeof(int8_t))
    r.btop = <int32_t *>calloc(n + 1, sizeof(int32_t))
    r.bsize = <int8_t *>calloc(n + 1, sizeof(int8_t))
    r.closure = <uint8_t *>calloc(n + 1, sizeof(uint8_t))
    r.active = <uint8_t *>calloc(n + 1, sizeof(uint8_t))
    r.tops = <int32_t *>calloc(n + 1, sizeof(int32_t))
    r.heads = <int32_t *>calloc(n + 1, sizeof(int32_t))
    r.path = <int32_t *>calloc(n + 1, sizeof(int32_t))
    r.merged = <int32_t *>calloc(n + 1, sizeof(int32_t))
    if (r.parent == NULL or r.fhead == NULL or r.fsize == NULL or r.btop == NULL
            or r.bsize == NULL or r.closure == NULL or r.active == NULL or r.tops == NULL
            or r.heads == NULL or r.path == NULL or r.merged == NULL):
        _free_reach(r)
        return NULL
    for j in range(n):
        p, lnz = Lp[j], Lnz[j]
        r.parent[j] = Li[p + 1] if lnz > 1 else -1
    j = 0
    while j < n:  # the forward solve's groups
        s = _forward_size(Lp, Li, Lnz, j)
        r.fsize[j] = <int8_t>s
        for t in range(s):
            r.fhead[j + t] = <int32_t>j
        j += s
    j = n - 1
    while j >= 0:  # the backward solve's groups
        s = _backward_size(Lp, Li, Lnz, j)
        r.bsize[j] = <int8_t>s
        for t in range(s):
            r.btop[j - t] = <int32_t>j
        j -= s
    return r


cdef void _reach_add(_Reach *r, Py_ssize_t row) noexcept:
    """Row ``row`` and its ancestors join the closure."""
    cdef Py_ssize_t top
    while row >= 0 and not r.closure[row]:
        r.closure[row] = 1
        top = r.btop[row]
        if not r.active[top]:
            r.active[top] = 1
            r.dirty = True
        row = r.parent[row]


cdef void _list_tops(_Reach *r) noexcept:
    cdef Py_ssize_t j = r.n - 1
    r.ntops = 0
    while j >= 0:
        if r.active[j]:
            r.tops[r.ntops] = <int32_t>j
            r.ntops += 1
        j -= r.bsize[j]
    r.dirty = False


cdef void _clear(_Reach *r) noexcept:
    """Zero X where the last solve wrote: its forward groups and its backward groups."""
    cdef Py_ssize_t a, j, t, c
    cdef double *X = r.X
    for a in range(r.nheads):
        j = r.heads[a]
        for t in range(r.fsize[j]):
            for c in range(_UNITS):
                X[_UNITS * (j + t) + c] = 0.0
    for a in range(r.ntops):
        j = r.tops[a]
        for t in range(r.bsize[j]):
            for c in range(_UNITS):
                X[_UNITS * (j - t) + c] = 0.0
    r.nheads = 0


cdef void _gather_heads(_Reach *r, const int64_t *cols, Py_ssize_t m) noexcept:
    """r.heads: the forward groups that hold a column of some column's path to the root
    (where the forward solve's right-hand side is not zero), ascending."""
    cdef Py_ssize_t c, row, np_, nm, a, b, out, last, h
    cdef int32_t *tmp
    r.nheads = 0
    for c in range(m):
        np_ = 0
        last = -1
        row = cols[c]
        while row >= 0:  # ascending: a parent's number is above its child's
            h = r.fhead[row]
            if h != last:
                r.path[np_] = <int32_t>h
                np_ += 1
                last = h
            row = r.parent[row]
        a = b = out = 0  # merge the path into heads (both ascending), once each
        nm = r.nheads
        while a < nm or b < np_:
            if b >= np_ or (a < nm and r.heads[a] < r.path[b]):
                r.merged[out] = r.heads[a]
                a += 1
            elif a >= nm or r.path[b] < r.heads[a]:
                r.merged[out] = r.path[b]
                b += 1
            else:
                r.merged[out] = r.heads[a]
                a += 1
                b += 1
            out += 1
        tmp = r.heads
        r.heads = r.merged
        r.merged = tmp
        r.nheads = out


cdef void _solve(_Reach *r, Py_ssize_t m) noexcept nogil:
    """L D L' x = b: L y = b (unit diagonal) on r.heads' groups, then D L' x = y on r.tops'
    groups (every row of the closure), for each of the m right-hand sides of X in turn (a
    pass over a group's rows per right-hand side measured faster here than one pass for
    all m)."""
    cdef Py_ssize_t a, c, j
    for a in range(r.nheads):  # forward
        j = r.heads[a]
        for c in range(m):
            _forward_group(r.Lp, r.Li, r.Lx, r.Lnz, r.X + c, _UNITS, j, r.fsize[j])
    for a in range(r.ntops):  # backward
        j = r.tops[a]
        for c in range(m):
            _backward_group(r.Lp, r.Li, r.Lx, r.Lnz, r.X + c, _UNITS, j, r.bsize[j])


cdef inline bint _chained(int *Lp, int *Li, int *Lnz, Py_ssize_t j) noexcept nogil:
    """Column j - 1 is column j's pattern plus itself (j its first off-diagonal row): the
    two can lie in one of CHOLMOD's groups; where they cannot, j starts a forward group."""
    return Lnz[j - 1] == Lnz[j] + 1 and Li[Lp[j - 1] + 1] == j


cdef void _tail_solve(cholmod_factor *L, double *X, Py_ssize_t first) noexcept nogil:
    """L D L' x = b in place (one right-hand side X, zero in rows < ``first``): CHOLMOD's
    simplicial forward solve from the group that holds row ``first`` (a group start found
    by walking back over chained columns; the greedy grouping from there is CHOLMOD's,
    since no group crosses an unchained pair), then its whole backward solve, the groups
    taken greedily as CHOLMOD takes them."""
    cdef int *Lp = <int *>L.p
    cdef int *Li = <int *>L.i
    cdef int *Lnz = <int *>L.nz
    cdef double *Lx = <double *>L.x
    cdef Py_ssize_t n = L.n, j = first, s
    while 0 < j < n and _chained(Lp, Li, Lnz, j):
        j -= 1
    while j < n:  # forward
        s = _forward_size(Lp, Li, Lnz, j)
        _forward_group(Lp, Li, Lx, Lnz, X, 1, j, s)
        j += s
    j = n - 1
    while j >= 0:  # backward
        s = _backward_size(Lp, Li, Lnz, j)
        _backward_group(Lp, Li, Lx, Lnz, X, 1, j, s)
        j -= s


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
    cdef _Reach *reach  # unit_solve's groups, closure and workspace (made at first use)
    cdef object work  # unit_solve's workspace as an array (n, UNIT_SOLVES)

    def __cinit__(self):
        cholmod_start(&self.c)
        self.c.print_ = 0
        self.c.supernodal = CHOLMOD_SIMPLICIAL
        self.c.nmethods = 1
        self.c.method[0].ordering = CHOLMOD_NATURAL
        self.c.postorder = 0
        self.L = NULL
        self.reach = NULL
        self.running = self.factorised = False

    def __dealloc__(self):
        if self.running:
            with nogil:
                nm_wait(&self.task)
            self.L = self.job.L
        _free_reach(self.reach)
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
        _free_reach(self.reach)  # the groups are those of the factor's pattern
        self.reach = NULL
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

    cdef int _natural(self, str what) except -1:
        """Raise unless the factor is factorised, simplicial LDL' and in natural order (the
        form whose solves unit_solve and solve_tail redo)."""
        if not self.factorised:
            raise RuntimeError("solve before factorise")
        if (self.L.is_super or self.L.is_ll or self.L.ordering != CHOLMOD_NATURAL
                or self.L.xtype != CHOLMOD_REAL):
            raise ValueError(f"{what} need a simplicial LDL' factor in natural order")
        return 0

    cdef _Reach *_reach(self) except NULL:
        cdef double[:, ::1] work
        if self.reach == NULL:
            self._natural("unit solves")
            self.work = np.zeros((self.L.n, _UNITS))
            work = self.work
            self.reach = _new_reach(self.L, &work[0, 0])
            if self.reach == NULL:
                raise MemoryError("unit solves: out of memory")
        return self.reach

    def reach_rows(self, const int64_t[::1] rows):
        """Rows at which later :meth:`unit_solve` calls are to give the solution (with
        their ancestors in the elimination tree; the set only grows)."""
        cdef _Reach *r = self._reach()
        cdef Py_ssize_t a
        for a in range(rows.shape[0]):
            if not 0 <= rows[a] < r.n:
                raise ValueError(f"reach_rows: row {rows[a]} outside 0..{r.n - 1}")
            _reach_add(r, rows[a])

    def solve_tail(self, const double[::1] b):
        """x with A x = b for one right-hand side, the numbers of :meth:`solve` bit for
        bit, its forward solve begun where b's leading zeros end: below the first nonzero
        row the forward solve only subtracts exact zeros, so it starts at the group of
        CHOLMOD's (see :meth:`unit_solve`) that holds that row, found by walking back over
        the chain of columns before it; the backward solve is CHOLMOD's whole one. psi0's
        right-hand side is zero but at the BL cells, which the kept order eliminates
        last."""
        cdef Py_ssize_t n, j, first
        self._natural("solve_tail's solves")
        n = self.L.n
        if b.shape[0] != n:
            raise ValueError(f"solve_tail: {b.shape[0]} rows for order {n}")
        out = np.empty(n)
        cdef double[::1] x = out
        first = n
        for j in range(n):
            x[j] = b[j]
            if first == n and b[j] != 0.0:
                first = j
        if n:
            with nogil:
                _tail_solve(self.L, &x[0], first)
        return out

    def groups(self):
        """(forward, backward): how many groups of one, two and three columns CHOLMOD's
        forward and backward solves take L's columns in (see :meth:`unit_solve`)."""
        cdef _Reach *r = self._reach()
        cdef Py_ssize_t j
        forward, backward = [0, 0, 0], [0, 0, 0]
        for j in range(r.n):
            if r.fhead[j] == j:
                forward[r.fsize[j] - 1] += 1
            if r.btop[j] == j:
                backward[r.bsize[j] - 1] += 1
        return forward, backward

    def unit_solve(self, const int64_t[::1] cols):
        """A^-1 e_j for each column number j of ``cols`` (1 to UNIT_SOLVES of them), the
        same numbers bit for bit as :meth:`solve` of the unit vectors, but only at the rows
        given to :meth:`reach_rows` so far and at every column ever given here (each
        joins those rows). The forward solve runs on the columns' paths to the root of the
        elimination tree (below them the right-hand side stays zero), the backward one on
        the ancestors of the rows asked for: the groups of columns CHOLMOD's simplicial
        solve takes, in its order, skipping those whose every term is zero or not asked
        for.

        Returns the workspace, an array (n, UNIT_SOLVES) whose column c holds the c-th
        solution at those rows (elsewhere anything); it is overwritten by the next call."""
        cdef _Reach *r = self._reach()
        cdef Py_ssize_t m = cols.shape[0], c
        if not 1 <= m <= _UNITS:
            raise ValueError(f"unit_solve: {m} columns, 1 to {_UNITS} allowed")
        for c in range(m):
            if not 0 <= cols[c] < r.n:
                raise ValueError(f"unit_solve: column {cols[c]} outside 0..{r.n - 1}")
        _clear(r)
        for c in range(m):
            _reach_add(r, cols[c])
        if r.dirty:
            _list_tops(r)
        for c in range(m):
            r.X[_UNITS * cols[c] + c] = 1.0
        _gather_heads(r, &cols[0], m)
        with nogil:
            _solve(r, m)
        return self.work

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
