/* A paced run on a thread of its own. The thread runs chunks of steps (hk_run) into a ring of
 * slots and the caller takes them in order, so what the caller does between chunks (the
 * observers, in Python) costs no deadline; the thread waits only when every slot is still
 * held, and then the wait shows as lateness. Counters under one mutex: chunk c goes into slot
 * c % n_slots once fewer than n_slots chunks are filled and not yet released. */
#define _POSIX_C_SOURCE 200809L
#include <pthread.h>
#include <stdlib.h>
#include <time.h>

#include "hk_kernel.h"

struct hk_pacer {
    hk_kernel *k;
    hk_slot *slots;
    int n_slots;
    int64_t k0, end, chunk, record_every, rec_capacity, start_ns, spin_ns;
    pthread_t thread;
    pthread_mutex_t lock;
    pthread_cond_t filled_cond, released_cond;
    int64_t filled, taken, released;   /* chunks */
    int stop, done;
};

static void *pace(void *arg) {
    hk_pacer *p = arg;
    int64_t k0 = p->k0, c;
    for (c = 0; k0 < p->end; c++) {
        hk_slot *s = &p->slots[c % p->n_slots];
        int64_t n = p->end - k0 < p->chunk ? p->end - k0 : p->chunk;
        int failed;
        pthread_mutex_lock(&p->lock);
        while (!p->stop && c - p->released >= p->n_slots)
            pthread_cond_wait(&p->released_cond, &p->lock);
        failed = p->stop;
        pthread_mutex_unlock(&p->lock);
        if (failed) break;
        failed = hk_run(p->k, k0, n, p->record_every, s->time, s->values, p->rec_capacity,
                        p->start_ns, p->spin_ns, s->lateness, &s->report);
        k0 += s->report.steps;
        pthread_mutex_lock(&p->lock);
        p->filled++;
        pthread_cond_signal(&p->filled_cond);
        pthread_mutex_unlock(&p->lock);
        if (failed) break;
    }
    pthread_mutex_lock(&p->lock);
    p->done = 1;
    pthread_cond_signal(&p->filled_cond);
    pthread_mutex_unlock(&p->lock);
    return NULL;
}

hk_pacer *hk_pacer_start(hk_kernel *k, hk_slot *slots, int n_slots, int64_t k0, int64_t n,
                         int64_t chunk, int64_t record_every, int64_t rec_capacity,
                         int64_t start_ns, int64_t spin_ns) {
    hk_pacer *p;
    if (!k || !slots || n_slots < 1 || chunk < 1 || n < 0) return NULL;
    p = calloc(1, sizeof *p);
    if (!p) return NULL;
    p->k = k;
    p->slots = slots;
    p->n_slots = n_slots;
    p->k0 = k0;
    p->end = k0 + n;
    p->chunk = chunk;
    p->record_every = record_every;
    p->rec_capacity = rec_capacity;
    p->start_ns = start_ns;
    p->spin_ns = spin_ns;
    pthread_mutex_init(&p->lock, NULL);
    pthread_cond_init(&p->filled_cond, NULL);
    pthread_cond_init(&p->released_cond, NULL);
    if (pthread_create(&p->thread, NULL, pace, p)) {   /* inherits the caller's scheduling */
        pthread_cond_destroy(&p->released_cond);
        pthread_cond_destroy(&p->filled_cond);
        pthread_mutex_destroy(&p->lock);
        free(p);
        return NULL;
    }
    return p;
}

int hk_pacer_next(hk_pacer *p, int64_t timeout_ns) {
    int slot = HK_PACER_WAIT;
    struct timespec until;
    clock_gettime(CLOCK_REALTIME, &until);   /* the clock of pthread_cond_timedwait */
    until.tv_sec += (time_t)(timeout_ns / 1000000000);
    until.tv_nsec += (long)(timeout_ns % 1000000000);
    if (until.tv_nsec >= 1000000000L) {
        until.tv_sec++;
        until.tv_nsec -= 1000000000L;
    }
    pthread_mutex_lock(&p->lock);
    while (p->taken == p->filled && !p->done) {
        if (pthread_cond_timedwait(&p->filled_cond, &p->lock, &until)) break;
    }
    if (p->taken < p->filled) slot = (int)(p->taken++ % p->n_slots);
    else if (p->done) slot = HK_PACER_OVER;
    pthread_mutex_unlock(&p->lock);
    return slot;
}

void hk_pacer_release(hk_pacer *p) {
    pthread_mutex_lock(&p->lock);
    if (p->released < p->taken) p->released++;
    pthread_cond_signal(&p->released_cond);
    pthread_mutex_unlock(&p->lock);
}

void hk_pacer_stop(hk_pacer *p) {
    pthread_mutex_lock(&p->lock);
    p->stop = 1;
    pthread_cond_signal(&p->released_cond);
    pthread_mutex_unlock(&p->lock);
}

void hk_pacer_free(hk_pacer *p) {
    if (!p) return;
    hk_pacer_stop(p);
    pthread_join(p->thread, NULL);
    pthread_cond_destroy(&p->released_cond);
    pthread_cond_destroy(&p->filled_cond);
    pthread_mutex_destroy(&p->lock);
    free(p);
}
