/* A binary min-heap of TYPE for the C searches (gridsearch.c, engine/spacetime.c):
 * DEFINE_HEAP(NAME, TYPE, BEFORE, FIRST) makes the struct NAME (items, n, cap) and
 * NAME_push (0, or -1 out of memory) and NAME_pop (the item that goes BEFORE all others;
 * the heap must not be empty). BEFORE(const TYPE *a, const TYPE *b): a pops first.
 * FIRST: the items room is made for at the first push. */
#ifndef CAMETA_HEAP_H
#define CAMETA_HEAP_H

#include <Python.h>
#include <stdlib.h>

#define DEFINE_HEAP(NAME, TYPE, BEFORE, FIRST)                                              \
    typedef struct {                                                                         \
        TYPE *items;                                                                         \
        Py_ssize_t n, cap;                                                                   \
    } NAME;                                                                                  \
                                                                                             \
    static int NAME##_push(NAME *h, TYPE it) {                                               \
        if (h->n == h->cap) {                                                                \
            Py_ssize_t cap = h->cap ? 2 * h->cap : (FIRST);                                  \
            TYPE *grown = realloc(h->items, sizeof(TYPE) * (size_t)cap);                     \
            if (!grown)                                                                      \
                return -1;                                                                   \
            h->items = grown;                                                                \
            h->cap = cap;                                                                    \
        }                                                                                    \
        Py_ssize_t i = h->n++;                                                               \
        while (i > 0) {                                                                      \
            Py_ssize_t up = (i - 1) / 2;                                                     \
            if (!BEFORE(&it, &h->items[up]))                                                 \
                break;                                                                       \
            h->items[i] = h->items[up];                                                      \
            i = up;                                                                          \
        }                                                                                    \
        h->items[i] = it;                                                                    \
        return 0;                                                                            \
    }                                                                                        \
                                                                                             \
    static TYPE NAME##_pop(NAME *h) {                                                        \
        TYPE top = h->items[0], last = h->items[--h->n];                                     \
        Py_ssize_t i = 0;                                                                    \
        for (;;) {                                                                           \
            Py_ssize_t c = 2 * i + 1;                                                        \
            if (c >= h->n)                                                                   \
                break;                                                                       \
            if (c + 1 < h->n && BEFORE(&h->items[c + 1], &h->items[c]))                      \
                c++;                                                                         \
            if (!BEFORE(&h->items[c], &last))                                                \
                break;                                                                       \
            h->items[i] = h->items[c];                                                       \
            i = c;                                                                           \
        }                                                                                    \
        if (h->n > 0)                                                                        \
            h->items[i] = last;                                                              \
        return top;                                                                          \
    }

#endif
