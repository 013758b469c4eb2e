"""The FMU state functions of the front library (``trainbridge.fmus.status_shim``), as C source.

``fmi2GetFMUstate`` / ``fmi2SetFMUstate`` / ``fmi2FreeFMUstate`` and the serialisation: a slave
that registered its whole rollback state as regions (``tb_fast.region``, ``ctl[4]`` set while it
runs) has its states saved as a copy of them (after its ``prepare`` function completed the state),
restored by copying back (only into regions of the same sizes: ``fmi2Error`` otherwise) and
serialised as :data:`SERIAL_MAGIC`, the lazy flag, the layout and the copy. Every other state is
PythonFMU's, wrapped in a ``tb_state`` so that the two kinds are told apart. The source follows
the front library's head (its types, ``tb_symbol``, ``tb_in``).
"""
from __future__ import annotations

#: First bytes of a serialised copy (the Python codec's states begin with ``TBSTATE1``).
SERIAL_MAGIC = b"TBCOPY01"

STATES = r"""/* --- FMU states: served here as copies of the slave's registered regions while it allows it
   (ctl[4]: its whole rollback state is in them), else PythonFMU's, wrapped ------------------- */
static size_t tb_region_total(const tb_fast *w)
{
    size_t i, total = 0;
    for (i = 0; i < w->n_regions; i++) total += w->region_bytes[i];
    return total;
}

static int tb_states_here(tb_fast *w)
{
    return w != NULL && w->ctl[0] && w->ctl[4] && w->n_regions > 0;
}

static int tb_same_layout(const tb_fast *w, const tb_state *st)
{
    size_t i;
    if (st->n_regions != (long long)w->n_regions || st->bytes != tb_region_total(w)) return 0;
    for (i = 0; i < w->n_regions; i++)
        if (st->region_bytes[i] != (long long)w->region_bytes[i]) return 0;
    return 1;
}

static void tb_copy_out(const tb_fast *w, tb_state *st)
{
    size_t i;
    char *p = (char *)st->data;
    for (i = 0; i < w->n_regions; i++) {
        memcpy(p, w->region[i], w->region_bytes[i]);
        p += w->region_bytes[i];
    }
    st->lazy = w->ctl[1];
    st->n_regions = (long long)w->n_regions;
    for (i = 0; i < TB_REGIONS; i++) st->region_bytes[i] = i < w->n_regions ? (long long)w->region_bytes[i] : 0;
}

static int tb_free_state(tb_fast *w, tb_state *st)
{
    static int (*f)(void *, void **);
    int status = 0;
    if (st == NULL) return 0;
    if (st->magic == TB_STATE_PY && st->inner != NULL) {
        if (f == NULL && (*(void **)&f = tb_symbol("fmi2FreeFMUstate")) == NULL) return TB_FATAL;
        status = f(tb_in(w), &st->inner);
    }
    st->magic = 0;
    free(st);
    return status;
}

static tb_state *tb_wrap(void *inner)
{
    tb_state *st = calloc(1, sizeof(tb_state)); /* no regions */
    if (st == NULL) return NULL;
    st->magic = TB_STATE_PY;
    st->inner = inner;
    return st;
}

__attribute__((visibility("default"))) int fmi2GetFMUstate(void *c, void **s)
{
    static int (*f)(void *, void **);
    tb_fast *w = c;
    tb_state *st = s ? *s : NULL;
    void *inner = NULL;
    int status;
    if (s == NULL) return TB_ERROR;
    if (tb_states_here(w) && (w->prepare == NULL || w->prepare(w->aux_ctx) == 0)) {
        size_t total = tb_region_total(w);
        if (st == NULL || st->magic != TB_STATE_C || st->bytes != total) { /* else updated in place */
            if (st != NULL && (status = tb_free_state(w, st)) > 1) return status;
            *s = NULL;
            st = malloc(sizeof(tb_state) + total);
            if (st == NULL) return TB_ERROR;
            st->magic = TB_STATE_C;
            st->inner = NULL;
            st->bytes = total;
        }
        tb_copy_out(w, st);
        *s = st;
        return 0;
    }
    if (st != NULL) { /* PythonFMU would make a new state and lose this one */
        if ((status = tb_free_state(w, st)) > 1) return status;
        *s = NULL;
    }
    if (f == NULL && (*(void **)&f = tb_symbol("fmi2GetFMUstate")) == NULL) return TB_FATAL;
    status = f(tb_in(c), &inner);
    if (inner == NULL) return status > 1 ? status : TB_ERROR;
    if ((*s = tb_wrap(inner)) == NULL) {
        static int (*g)(void *, void **);
        if (g != NULL || (*(void **)&g = tb_symbol("fmi2FreeFMUstate")) != NULL) g(tb_in(c), &inner);
        return TB_ERROR;
    }
    return status;
}

__attribute__((visibility("default"))) int fmi2SetFMUstate(void *c, void *s)
{
    static int (*f)(void *, void *);
    tb_fast *w = c;
    tb_state *st = s;
    size_t i;
    const char *p;
    if (st == NULL) return TB_ERROR;
    if (st->magic == TB_STATE_PY) {
        if (f == NULL && (*(void **)&f = tb_symbol("fmi2SetFMUstate")) == NULL) return TB_FATAL;
        return f(tb_in(c), st->inner);
    }
    /* a copy of the regions: only into an instance whose regions have its layout */
    if (st->magic != TB_STATE_C || !tb_states_here(w) || !tb_same_layout(w, st)) return TB_ERROR;
    p = (const char *)st->data;
    for (i = 0; i < w->n_regions; i++) {
        memcpy(w->region[i], p, w->region_bytes[i]);
        p += w->region_bytes[i];
    }
    w->ctl[1] = (int)st->lazy;
    return 0;
}

__attribute__((visibility("default"))) int fmi2FreeFMUstate(void *c, void **s)
{
    int status;
    if (s == NULL || *s == NULL) return 0;
    status = tb_free_state(c, *s);
    *s = NULL;
    return status;
}

/* A copy of the regions serialises as 8 magic bytes, the lazy flag, the layout and the copy. */
__attribute__((visibility("default"))) int fmi2SerializedFMUstateSize(void *c, void *s, size_t *n)
{
    static int (*f)(void *, void *, size_t *);
    tb_state *st = s;
    if (st == NULL || n == NULL) return TB_ERROR;
    if (st->magic == TB_STATE_C) {
        *n = TB_SERIAL_HEAD + st->bytes;
        return 0;
    }
    if (st->magic != TB_STATE_PY) return TB_ERROR;
    if (f == NULL && (*(void **)&f = tb_symbol("fmi2SerializedFMUstateSize")) == NULL) return TB_FATAL;
    return f(tb_in(c), st->inner, n);
}

__attribute__((visibility("default"))) int fmi2SerializeFMUstate(void *c, void *s, char *b, size_t n)
{
    static int (*f)(void *, void *, char *, size_t);
    tb_state *st = s;
    if (st == NULL || b == NULL) return TB_ERROR;
    if (st->magic == TB_STATE_C) {
        if (n < TB_SERIAL_HEAD + st->bytes) return TB_ERROR;
        memcpy(b, tb_serial_magic, 8);
        memcpy(b + 8, &st->lazy, 8 * (2 + TB_REGIONS));
        memcpy(b + TB_SERIAL_HEAD, st->data, st->bytes);
        return 0;
    }
    if (st->magic != TB_STATE_PY) return TB_ERROR;
    if (f == NULL && (*(void **)&f = tb_symbol("fmi2SerializeFMUstate")) == NULL) return TB_FATAL;
    return f(tb_in(c), st->inner, b, n);
}

__attribute__((visibility("default"))) int fmi2DeSerializeFMUstate(void *c, const char *b, size_t n, void **s)
{
    static int (*f)(void *, const char *, size_t, void **);
    tb_state *st;
    void *inner = NULL;
    int status;
    if (b == NULL || s == NULL) return TB_ERROR;
    st = *s;
    if (st != NULL && (st->magic == TB_STATE_C || st->magic == TB_STATE_PY)) { /* a state given for reuse */
        if ((status = tb_free_state(c, st)) > 1) return status;
        *s = NULL;
    }
    if (n >= TB_SERIAL_HEAD && memcmp(b, tb_serial_magic, 8) == 0) {
        st = malloc(sizeof(tb_state) + (n - TB_SERIAL_HEAD));
        if (st == NULL) return TB_ERROR;
        st->magic = TB_STATE_C;
        st->inner = NULL;
        st->bytes = n - TB_SERIAL_HEAD;
        memcpy(&st->lazy, b + 8, 8 * (2 + TB_REGIONS));
        memcpy(st->data, b + TB_SERIAL_HEAD, n - TB_SERIAL_HEAD);
        *s = st;
        return 0;
    }
    if (f == NULL && (*(void **)&f = tb_symbol("fmi2DeSerializeFMUstate")) == NULL) return TB_FATAL;
    status = f(tb_in(c), b, n, &inner);
    if (inner == NULL) return status > 1 ? status : TB_ERROR;
    if ((*s = tb_wrap(inner)) == NULL) return TB_ERROR;
    return status;
}
"""
