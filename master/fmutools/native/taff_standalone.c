/* The binary of the standalone TAFF FMU (binaries/linux64/taff_standalone.so): an FMI 2.0
 * Co-Simulation shim that links nothing but libc and runs the flight software in a process of its
 * own, the target (taff_target/server.py, or the same frozen with its interpreter and numpy),
 * talking to it over one stream socket with the link of taff_target/ (CCSDS Space Packets, the
 * message set and blocks of taff_target/layout.py; its C rendering taff_link_layout.h is generated
 * at build time by master/fmutools/standalone.py from the unit's interface).
 *
 * Values.  Every variable of the unit (TL_VARIABLES, start values included) and the one String
 * parameter `target_address` (value reference TL_N_VARIABLES) live in the instance; fmi2Get* and
 * fmi2Set* never touch the link.  fmi2ExitInitializationMode sends INITIALIZE (experiment, every
 * parameter and input) and keeps the outputs of its reply; fmi2DoStep sends STEP (time, step, every
 * input) and keeps the reply's outputs; fmi2SetFMUstate keeps every value of its reply.
 *
 * The target, when and where.
 *  - The FMU's own target, <resources>/target/taff-target, when the FMU carries one: started and
 *    linked at fmi2Instantiate (fork + exec, one end of a socketpair(AF_UNIX) as
 *    `--fd 3 --parent-pid <host pid> --quiet`, every other descriptor closed, its own process
 *    group; then the link: greeting, digest check, HELLO, INSTANTIATE), so a target that cannot
 *    start fails fmi2Instantiate (NULL, logged) and the target's 10 s handshake limit never meets
 *    a host that takes its time before initialising.
 *  - target_address `tcp://HOST:PORT` or `HOST:PORT` (HOST alone: port 7300) set: a running target
 *    over TCP (TCP_NODELAY), linked at the first call that needs the target:
 *    fmi2ExitInitializationMode (it sends INITIALIZE), or an fmi2GetFMUstate / fmi2SetFMUstate
 *    before it.  FMI 2.0 sets parameters after fmi2Instantiate, up to and in initialization mode
 *    (the C example host sets its start values there), so the address is known only then.  The
 *    FMU's own target, if it was started, is then stopped unused (FREE, reaped).
 *  - neither (a link-only FMU, target_address empty): fmi2ExitInitializationMode fails with a
 *    message asking for target_address.
 *  target_address cannot change once the instance's values went to a target (INITIALIZE or a state).
 *
 * Environment.  TAFF_TARGET_TOKEN_FILE: the file holding the target's shared secret (surrounding
 * whitespace stripped, as the target's --token-file): the HELLO carries HMAC-SHA256(secret, the
 * greeting's nonce).  TAFF_LINK_TIMEOUT_S (default 5): how long a reply may take (SO_RCVTIMEO,
 * SO_SNDTIMEO, TCP connect); a started target has max(that, 30 s) for its greeting.
 *
 * Faults.  A target that closes, resets, sends what the framing refuses or stays silent past the
 * timeout makes the call return fmi2Error with one log line (category taffLink) naming the target,
 * the call and the simulation time; the instance is then broken: every later call returns
 * fmi2Error (fmi2Get* still fill in the last values), fmi2FreeInstance frees it.  A request the
 * target refuses (REFUSED) is fmi2Error with its reason, the link stays up.  A reply's status
 * (OK, Warning, Discard, Error, Fatal) is the call's.  What the flight software logs arrives as
 * EVENT packets before the reply and goes to the host's logger with its category and status.
 *
 * fmi2FreeInstance sends FREE, closes the socket and reaps its own target (waits up to 2 s, then
 * SIGKILL).  The target also exits at the end of its socket and when its parent process is gone,
 * so a host that dies leaves no process behind.  No global mutable state: two instances are
 * independent, and instances may live on different threads.  Linux (glibc); FMI 2.0 types below.
 */
#define _GNU_SOURCE
#include <errno.h>
#include <fcntl.h>
#include <math.h>
#include <netdb.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <signal.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/resource.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <sys/syscall.h>
#include <sys/types.h>
#include <sys/uio.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

#include "taff_link_layout.h"
#include "taff_sha256.c"

#ifndef TAFF_GUID
#error "TAFF_GUID (the FMU's GUID, a C string) must be defined"
#endif
#ifndef TAFF_BUILD
#define TAFF_BUILD "taff_standalone"
#endif
#define MODEL "taff_standalone"
#define EXPORT __attribute__((visibility("default")))
#define VR_TARGET_ADDRESS TL_N_VARIABLES
#define DEFAULT_PORT "7300"
#define DEFAULT_TIMEOUT_S 5.0
#define START_TIMEOUT_S 30.0
#define REAP_TIMEOUT_S 2.0
#define TARGET_RELATIVE "/target/taff-target"
#define HEADER 6
#define HIST_US 20000 /* per-step round trip histogram, 1 us bins */

/* ------------------------------------------------------------------ FMI 2.0 types (fmi2TypesPlatform.h, fmi2FunctionTypes.h) */
typedef void *fmi2Component;
typedef void *fmi2ComponentEnvironment;
typedef void *fmi2FMUstate;
typedef unsigned int fmi2ValueReference;
typedef double fmi2Real;
typedef int fmi2Integer;
typedef int fmi2Boolean;
typedef char fmi2Char;
typedef const fmi2Char *fmi2String;
typedef char fmi2Byte;
typedef enum { fmi2OK, fmi2Warning, fmi2Discard, fmi2Error, fmi2Fatal, fmi2Pending } fmi2Status;
typedef enum { fmi2ModelExchange, fmi2CoSimulation } fmi2Type;
typedef enum { fmi2DoStepStatus, fmi2PendingStatus, fmi2LastSuccessfulTime, fmi2Terminated } fmi2StatusKind;
typedef void (*fmi2CallbackLogger)(fmi2ComponentEnvironment, fmi2String, fmi2Status, fmi2String, fmi2String, ...);
typedef struct {
    fmi2CallbackLogger logger;
    void *(*allocateMemory)(size_t, size_t);
    void (*freeMemory)(void *);
    void (*stepFinished)(fmi2ComponentEnvironment, fmi2Status);
    fmi2ComponentEnvironment componentEnvironment;
} fmi2CallbackFunctions;

/* ------------------------------------------------------------------ the instance */
enum phase { INSTANTIATED, INITIALIZATION, STEPPING, TERMINATED };
enum { CAT_WARNING, CAT_DISCARD, CAT_ERROR, CAT_FATAL, CAT_ALL, CAT_LINK, CAT_EVENTS, N_CATEGORIES };
static const char *const CATEGORIES[N_CATEGORIES] = {"logStatusWarning", "logStatusDiscard", "logStatusError",
                                                     "logStatusFatal", "logAll", "taffLink", "taffEvents"};
static const char *const STATUS_NAMES[] = {"OK", "Warning", "Discard", "Error", "Fatal", "Pending"};

typedef struct {
    char *name, *resources; /* instance name; the resources folder (a path) */
    fmi2CallbackFunctions cb;
    int logging_on;
    unsigned categories; /* bit per CATEGORIES entry */
    double real[TL_N_VARIABLES];
    int32_t integer[TL_N_VARIABLES]; /* Integer and Boolean (0/1) values */
    char *address;                   /* target_address */
    double start_time, stop_time, time;
    int stop_defined;
    enum phase phase;
    /* the link */
    int fd;             /* -1: none */
    pid_t child;        /* the FMU's own target, 0: none */
    int linked, broken; /* handshake done; the link is lost (every call fmi2Error) */
    int own_link;       /* linked to the FMU's own target */
    int committed;      /* the target holds this instance's values (INITIALIZE or a state sent): target_address is fixed */
    char peer[1024];    /* the target as messages name it */
    const char *hint;   /* said after the reason of a lost link */
    char target_build[256];
    double timeout_s;
    uint16_t count_out, count_in[2]; /* 14-bit sequence counts: APID_IN; APID_OUT, APID_EVENTS */
    unsigned char *rbuf;             /* receive buffer: [rpos, rlen) unread */
    size_t rpos, rlen, rcap;
    unsigned char *msg; /* a segmented message, joined */
    size_t msg_cap;
    unsigned char *sbuf; /* the next request's body */
    size_t scap;
    /* timing of the steps: round trip minus the flight software's CPU time */
    uint64_t steps, cpu_ns_sum, over;
    uint32_t *hist;
} Instance;

typedef struct {
    uint32_t magic;
    size_t n;
    unsigned char bytes[];
} State;
#define STATE_MAGIC 0x54414653u /* "TAFS" */

/* ------------------------------------------------------------------ logging */
static void vlog(Instance *in, fmi2Status status, int category, const char *category_name, const char *fmt, va_list ap) {
    int wanted = status >= fmi2Error || (in->logging_on && ((in->categories >> CAT_ALL) & 1 || (category >= 0 && (in->categories >> category) & 1)));
    if (!wanted) return;
    char text[2048];
    vsnprintf(text, sizeof text, fmt, ap);
    if (in->cb.logger)
        in->cb.logger(in->cb.componentEnvironment, in->name ? in->name : MODEL, status, category_name, "%s", text);
    else
        fprintf(stderr, "%s: %s\n", in->name ? in->name : MODEL, text);
}

__attribute__((format(printf, 3, 4))) static void say(Instance *in, fmi2Status status, const char *fmt, ...) {
    int cat = status == fmi2Warning ? CAT_WARNING : status == fmi2Discard ? CAT_DISCARD : status == fmi2Error ? CAT_ERROR
              : status == fmi2Fatal ? CAT_FATAL : CAT_ALL;
    va_list ap;
    va_start(ap, fmt);
    vlog(in, status, cat, CATEGORIES[cat], fmt, ap);
    va_end(ap);
}

__attribute__((format(printf, 3, 4))) static void say_link(Instance *in, fmi2Status status, const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    vlog(in, status, CAT_LINK, "taffLink", fmt, ap);
    va_end(ap);
}

static const char *error_text(int err, char *buf, size_t n) {
    return strerror_r(err, buf, n); /* GNU: returns the text */
}

/* A broken link: one line, and every later call fails. */
__attribute__((format(printf, 3, 4))) static fmi2Status link_lost(Instance *in, const char *call, const char *fmt, ...) {
    char why[1024];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(why, sizeof why, fmt, ap);
    va_end(ap);
    in->broken = 1;
    char ended[96] = "";
    if (in->child > 0) { /* the FMU's own target: how it ended, if it did (it closes its socket as it exits) */
        for (int k = 0; k < 50; k++) {
            int st;
            pid_t r = waitpid(in->child, &st, WNOHANG);
            if (r == in->child) {
                if (WIFEXITED(st)) snprintf(ended, sizeof ended, " (the target exited with status %d)", WEXITSTATUS(st));
                else if (WIFSIGNALED(st)) snprintf(ended, sizeof ended, " (the target was killed by signal %d)", WTERMSIG(st));
                in->child = 0;
                break;
            }
            if (r < 0 && errno != EINTR) break;
            struct timespec ts = {0, 4000000};
            nanosleep(&ts, NULL);
        }
    }
    say_link(in, fmi2Error, MODEL ": target %s: %s%s%s, in %s at t = %.17g s; the instance is unusable (every later call returns fmi2Error)",
             in->peer[0] ? in->peer : "(none)", why, ended, in->hint ? in->hint : "", call, in->time);
    return fmi2Error;
}

/* ------------------------------------------------------------------ big-endian values */
static void put_u16(unsigned char *p, uint16_t v) { p[0] = (unsigned char)(v >> 8), p[1] = (unsigned char)v; }
static void put_u32(unsigned char *p, uint32_t v) {
    for (int i = 0; i < 4; i++) p[i] = (unsigned char)(v >> (24 - 8 * i));
}
static void put_u64(unsigned char *p, uint64_t v) {
    for (int i = 0; i < 8; i++) p[i] = (unsigned char)(v >> (56 - 8 * i));
}
static void put_f64(unsigned char *p, double d) {
    uint64_t v;
    memcpy(&v, &d, 8);
    put_u64(p, v);
}
static uint16_t get_u16(const unsigned char *p) { return (uint16_t)(p[0] << 8 | p[1]); }
static uint32_t get_u32(const unsigned char *p) { return (uint32_t)p[0] << 24 | (uint32_t)p[1] << 16 | (uint32_t)p[2] << 8 | p[3]; }
static uint64_t get_u64(const unsigned char *p) {
    uint64_t v = 0;
    for (int i = 0; i < 8; i++) v = v << 8 | p[i];
    return v;
}
static double get_f64(const unsigned char *p) {
    uint64_t v = get_u64(p);
    double d;
    memcpy(&d, &v, 8);
    return d;
}

/* A block's values (its value references in order, each as its type travels); returns the bytes written. */
static size_t put_block(const Instance *in, unsigned char *p, const unsigned *vrs, size_t count) {
    unsigned char *start = p;
    for (size_t k = 0; k < count; k++) {
        unsigned vr = vrs[k];
        switch (TL_VARIABLES[vr].type) {
        case TL_REAL: put_f64(p, in->real[vr]), p += 8; break;
        case TL_INTEGER: put_u32(p, (uint32_t)in->integer[vr]), p += 4; break;
        case TL_BOOLEAN: *p++ = in->integer[vr] ? 1 : 0; break;
        }
    }
    return (size_t)(p - start);
}

static size_t get_block(Instance *in, const unsigned char *p, const unsigned *vrs, size_t count) {
    const unsigned char *start = p;
    for (size_t k = 0; k < count; k++) {
        unsigned vr = vrs[k];
        switch (TL_VARIABLES[vr].type) {
        case TL_REAL: in->real[vr] = get_f64(p), p += 8; break;
        case TL_INTEGER: in->integer[vr] = (int32_t)get_u32(p), p += 4; break;
        case TL_BOOLEAN: in->integer[vr] = *p++ ? 1 : 0; break;
        }
    }
    return (size_t)(p - start);
}

static void start_values(Instance *in) {
    for (unsigned vr = 0; vr < TL_N_VARIABLES; vr++) {
        in->real[vr] = TL_VARIABLES[vr].start;
        in->integer[vr] = TL_VARIABLES[vr].type == TL_BOOLEAN ? TL_VARIABLES[vr].start != 0 : (int32_t)TL_VARIABLES[vr].start;
    }
}

/* ------------------------------------------------------------------ framing: CCSDS Space Packets */
static double now_s(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static int set_timeout(int fd, double seconds) {
    struct timeval tv = {(time_t)seconds, (suseconds_t)((seconds - (double)(time_t)seconds) * 1e6)};
    if (tv.tv_sec == 0 && tv.tv_usec == 0) tv.tv_usec = 1;
    return setsockopt(fd, SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof tv) | setsockopt(fd, SOL_SOCKET, SO_SNDTIMEO, &tv, sizeof tv);
}

/* Send one message on APID_IN (segmented above TL_MAX_PACKET_DATA); 0 or -1 with *why set. */
static int send_message(Instance *in, const unsigned char *body, size_t n, char *why, size_t why_n) {
    size_t done = 0;
    int first = 1;
    while (done < n) {
        size_t chunk = n - done > TL_MAX_PACKET_DATA ? TL_MAX_PACKET_DATA : n - done;
        int last = done + chunk == n;
        unsigned flags = first && last ? 3 : first ? 1 : last ? 2 : 0;
        unsigned char h[HEADER];
        put_u16(h, (uint16_t)(1u << 12 | TL_APID_IN)); /* version 0, TC, no secondary header */
        put_u16(h + 2, (uint16_t)(flags << 14 | in->count_out));
        put_u16(h + 4, (uint16_t)(chunk - 1));
        in->count_out = (uint16_t)((in->count_out + 1) % 16384);
        struct iovec iov[2] = {{h, HEADER}, {(void *)(body + done), chunk}};
        struct msghdr mh = {0};
        mh.msg_iov = iov, mh.msg_iovlen = 2;
        size_t left = HEADER + chunk;
        while (left > 0) {
            ssize_t sent = sendmsg(in->fd, &mh, MSG_NOSIGNAL);
            if (sent < 0) {
                if (errno == EINTR) continue;
                char e[128];
                if (errno == EAGAIN || errno == EWOULDBLOCK) snprintf(why, why_n, "could not send within %g s", in->timeout_s);
                else snprintf(why, why_n, "connection lost: %s", error_text(errno, e, sizeof e));
                return -1;
            }
            left -= (size_t)sent;
            while (sent > 0 && mh.msg_iovlen > 0) { /* advance past what was sent */
                size_t take = (size_t)sent < mh.msg_iov[0].iov_len ? (size_t)sent : mh.msg_iov[0].iov_len;
                mh.msg_iov[0].iov_base = (char *)mh.msg_iov[0].iov_base + take;
                mh.msg_iov[0].iov_len -= take;
                sent -= (ssize_t)take;
                if (mh.msg_iov[0].iov_len == 0) mh.msg_iov++, mh.msg_iovlen--;
            }
        }
        done += chunk, first = 0;
    }
    return 0;
}

/* At least `need` unread bytes in the receive buffer; 0 or -1 with *why set. */
static int fill(Instance *in, size_t need, char *why, size_t why_n) {
    while (in->rlen - in->rpos < need) {
        if (in->rpos > 0) {
            memmove(in->rbuf, in->rbuf + in->rpos, in->rlen - in->rpos);
            in->rlen -= in->rpos, in->rpos = 0;
        }
        ssize_t got = recv(in->fd, in->rbuf + in->rlen, in->rcap - in->rlen, 0);
        if (got > 0) {
            in->rlen += (size_t)got;
            continue;
        }
        if (got == 0) {
            snprintf(why, why_n, in->rlen ? "connection closed mid-packet" : "connection closed by the target");
            return -1;
        }
        if (errno == EINTR) continue;
        char e[128];
        if (errno == EAGAIN || errno == EWOULDBLOCK) snprintf(why, why_n, "no answer within %g s", in->timeout_s);
        else snprintf(why, why_n, "connection lost: %s", error_text(errno, e, sizeof e));
        return -1;
    }
    return 0;
}

/* One packet: its APID, sequence flags and data (valid until the next receive); 0, or -1 with *why. */
static int receive_packet(Instance *in, unsigned *apid, unsigned *flags, const unsigned char **data, size_t *n, char *why, size_t why_n) {
    if (fill(in, HEADER, why, why_n)) return -1;
    const unsigned char *h = in->rbuf + in->rpos;
    unsigned word = get_u16(h), seq = get_u16(h + 2);
    size_t len = (size_t)get_u16(h + 4) + 1;
    unsigned version = word >> 13, type = (word >> 12) & 1, secondary = (word >> 11) & 1;
    *apid = word & 0x7FF, *flags = seq >> 14, seq &= 0x3FFF;
    if (version != 0) return snprintf(why, why_n, "unreadable reply: packet version %u, expected 0", version), -1;
    if (type != 0) return snprintf(why, why_n, "unreadable reply: packet type TC, expected TM"), -1;
    if (secondary) return snprintf(why, why_n, "unreadable reply: secondary header flag set"), -1;
    int slot = *apid == TL_APID_OUT ? 0 : *apid == TL_APID_EVENTS ? 1 : -1;
    if (slot < 0) return snprintf(why, why_n, "unreadable reply: APID 0x%03X is not one this end receives", *apid), -1;
    if (seq != in->count_in[slot])
        return snprintf(why, why_n, "unreadable reply: sequence count %u on APID 0x%03X, expected %u", seq, *apid, in->count_in[slot]), -1;
    in->count_in[slot] = (uint16_t)((seq + 1) % 16384);
    if (fill(in, HEADER + len, why, why_n)) return -1;
    *data = in->rbuf + in->rpos + HEADER, *n = len;
    in->rpos += HEADER + len;
    return 0;
}

/* The next message (segments joined): 0, or -1 with *why. */
static int receive_message(Instance *in, unsigned *apid, const unsigned char **data, size_t *n, char *why, size_t why_n) {
    unsigned flags;
    if (receive_packet(in, apid, &flags, data, n, why, why_n)) return -1;
    if (flags == 3) return 0;
    if (flags != 1) return snprintf(why, why_n, "unreadable reply: a segment without a first segment"), -1;
    size_t size = 0;
    unsigned first = *apid;
    for (;;) {
        if (size + *n > TL_MAX_MESSAGE) return snprintf(why, why_n, "unreadable reply: message above %d bytes (oversized)", TL_MAX_MESSAGE), -1;
        if (size + *n > in->msg_cap) {
            size_t cap = in->msg_cap ? in->msg_cap : 1 << 17;
            while (cap < size + *n) cap *= 2;
            unsigned char *grown = realloc(in->msg, cap);
            if (!grown) return snprintf(why, why_n, "out of memory"), -1;
            in->msg = grown, in->msg_cap = cap;
        }
        memcpy(in->msg + size, *data, *n);
        size += *n;
        if (flags == 2) break;
        if (receive_packet(in, apid, &flags, data, n, why, why_n)) return -1;
        if (*apid != first || flags == 3 || flags == 1)
            return snprintf(why, why_n, "unreadable reply: segment group on APID 0x%03X interrupted", first), -1;
    }
    *data = in->msg, *n = size;
    return 0;
}

/* ------------------------------------------------------------------ one request, one reply */
typedef enum { REPLY_OK, REPLY_REFUSED, REPLY_LOST } reply_kind;

static void forward_event(Instance *in, const unsigned char *d, size_t n) {
    /* u8 code, u8 status, text category, text message */
    if (n < 4) return;
    unsigned status = d[1];
    size_t cn = get_u16(d + 2);
    if (4 + cn + 2 > n) return;
    size_t mn = get_u16(d + 4 + cn);
    if (6 + cn + mn > n) return;
    char category[256], message[4096];
    snprintf(category, sizeof category, "%.*s", (int)cn, (const char *)d + 4);
    snprintf(message, sizeof message, "%.*s", (int)mn, (const char *)d + 6 + cn);
    int cat = -1;
    for (int k = 0; k < N_CATEGORIES; k++)
        if (!strcmp(category, CATEGORIES[k])) cat = k;
    int wanted = status >= fmi2Error || (in->logging_on && ((in->categories >> CAT_ALL) & 1 || (cat >= 0 && (in->categories >> cat) & 1)));
    if (!wanted) return;
    if (in->cb.logger)
        in->cb.logger(in->cb.componentEnvironment, in->name, (fmi2Status)(status <= fmi2Pending ? status : fmi2Error), category, "%s", message);
    else
        fprintf(stderr, "%s: [%s] %s\n", in->name, category, message);
}

/* Wait for the reply `code` (events before it go to the logger); data, n: the reply. */
static reply_kind await_reply(Instance *in, unsigned code, const char *call, const unsigned char **data, size_t *n) {
    char why[1024];
    for (;;) {
        unsigned apid;
        if (receive_message(in, &apid, data, n, why, sizeof why)) return link_lost(in, call, "%s", why), REPLY_LOST;
        if (apid == TL_APID_EVENTS) {
            forward_event(in, *data, *n);
            continue;
        }
        unsigned got = (*data)[0];
        if (got == TL_REFUSED) {
            size_t rn = *n >= 3 ? get_u16(*data + 1) : 0;
            if (3 + rn > *n) rn = *n > 3 ? *n - 3 : 0;
            say_link(in, fmi2Error, MODEL ": target %s refused the request of %s at t = %.17g s: %.*s", in->peer, call, in->time, (int)rn,
                     (const char *)*data + 3);
            return REPLY_REFUSED;
        }
        if (got != code) return link_lost(in, call, "unreadable reply: reply 0x%02X, expected 0x%02X", got, code), REPLY_LOST;
        return REPLY_OK;
    }
}

/* Send the request in->sbuf[0..n) and wait for its reply; returns the reply's status, or fmi2Error.
 * `size`: the exact reply length its layout has (0: at least 2). */
static fmi2Status request(Instance *in, size_t n, const char *call, size_t size, const unsigned char **reply, size_t *reply_n) {
    char why[1024];
    const unsigned char *data;
    size_t got;
    *reply = NULL;
    if (reply_n) *reply_n = 0;
    if (send_message(in, in->sbuf, n, why, sizeof why)) return link_lost(in, call, "%s", why);
    reply_kind kind = await_reply(in, in->sbuf[0] | TL_REPLY, call, &data, &got);
    if (kind != REPLY_OK) return fmi2Error;
    if ((size && got != size) || got < 2)
        return link_lost(in, call, "unreadable reply: 0x%02X of %zu bytes, its layout has %zu", data[0], got, size ? size : 2);
    *reply = data;
    if (reply_n) *reply_n = got;
    unsigned status = data[1];
    return status <= fmi2Fatal ? (fmi2Status)status : fmi2Error;
}

static int reserve(Instance *in, size_t n) {
    if (n <= in->scap) return 0;
    unsigned char *grown = realloc(in->sbuf, n);
    if (!grown) return -1;
    in->sbuf = grown, in->scap = n;
    return 0;
}

/* ------------------------------------------------------------------ the target */
static void reap(Instance *in, double wait_s) {
    if (in->child <= 0) return;
    double until = now_s() + wait_s;
    for (;;) {
        int st;
        pid_t r = waitpid(in->child, &st, WNOHANG);
        if (r == in->child || (r < 0 && errno != EINTR)) break; /* gone (or not ours to wait for: ECHILD) */
        if (r == 0 && now_s() >= until) {
            kill(in->child, SIGKILL);
            while (waitpid(in->child, &st, 0) < 0 && errno == EINTR) {}
            break;
        }
        struct timespec ts = {0, 2000000};
        nanosleep(&ts, NULL);
    }
    in->child = 0;
}

static void close_link(Instance *in) {
    if (in->fd >= 0) close(in->fd);
    in->fd = -1;
    in->linked = 0;
    in->count_out = in->count_in[0] = in->count_in[1] = 0;
    in->rpos = in->rlen = 0;
}

/* Start <resources>/target/taff-target on one end of a socketpair; 0, or -1 logged. */
static int spawn_target(Instance *in, const char *exe) {
    int sv[2], errpipe[2];
    char e[128];
    if (socketpair(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0, sv)) {
        say_link(in, fmi2Error, MODEL ": fmi2Instantiate failed: socketpair: %s", error_text(errno, e, sizeof e));
        return -1;
    }
    if (pipe2(errpipe, O_CLOEXEC)) {
        say_link(in, fmi2Error, MODEL ": fmi2Instantiate failed: pipe: %s", error_text(errno, e, sizeof e));
        close(sv[0]), close(sv[1]);
        return -1;
    }
    /* everything the child needs, made before fork (only async-signal-safe calls after it) */
    char parent[32];
    snprintf(parent, sizeof parent, "%ld", (long)getpid());
    char *argv[] = {(char *)exe, "--fd", "3", "--parent-pid", parent, "--quiet", NULL};
    struct rlimit rl;
    long max_fd = getrlimit(RLIMIT_NOFILE, &rl) == 0 && rl.rlim_cur != RLIM_INFINITY ? (long)rl.rlim_cur : 65536;
    if (max_fd > 65536) max_fd = 65536;
    extern char **environ;
    pid_t pid = fork();
    if (pid < 0) {
        say_link(in, fmi2Error, MODEL ": fmi2Instantiate failed: fork: %s", error_text(errno, e, sizeof e));
        close(sv[0]), close(sv[1]), close(errpipe[0]), close(errpipe[1]);
        return -1;
    }
    if (pid == 0) { /* the child: async-signal-safe calls only */
        int s = fcntl(sv[1], F_DUPFD, 5), w = fcntl(errpipe[1], F_DUPFD, 5);
        if (s < 0 || w < 0 || dup2(s, 3) < 0 || dup2(w, 4) < 0 || fcntl(4, F_SETFD, FD_CLOEXEC) < 0) {
            int err = errno;
            ssize_t ignored = write(errpipe[1], &err, sizeof err);
            (void)ignored;
            _exit(127);
        }
#ifdef SYS_close_range
        if (syscall(SYS_close_range, 5u, ~0u, 0u) != 0)
#endif
            for (long fd = 5; fd < max_fd; fd++) close((int)fd);
        sigset_t all;
        sigemptyset(&all);
        sigprocmask(SIG_SETMASK, &all, NULL);
        setpgid(0, 0); /* not in the host's process group: a Ctrl-C goes to the host, the target follows it */
        execve(exe, argv, environ);
        int err = errno;
        ssize_t ignored = write(4, &err, sizeof err);
        (void)ignored;
        _exit(127);
    }
    close(sv[1]), close(errpipe[1]);
    int err = 0;
    ssize_t got;
    while ((got = read(errpipe[0], &err, sizeof err)) < 0 && errno == EINTR) {}
    close(errpipe[0]);
    in->child = pid, in->fd = sv[0];
    if (got > 0) {
        say_link(in, fmi2Error, MODEL ": fmi2Instantiate failed: cannot start the FMU's target %s: %s", exe, error_text(err, e, sizeof e));
        close_link(in);
        reap(in, 0.5);
        return -1;
    }
    snprintf(in->peer, sizeof in->peer, "%s (pid %ld, the FMU's own)", exe, (long)pid);
    say_link(in, fmi2OK, MODEL ": started the target %s (pid %ld)", exe, (long)pid);
    return 0;
}

/* Connect to target_address over TCP: 0, or -1 (logged, broken). */
static int connect_tcp(Instance *in, const char *call) {
    char text[512], host[512], port[32];
    const char *s = in->address;
    while (*s == ' ' || *s == '\t') s++;
    snprintf(text, sizeof text, "%s", strncmp(s, "tcp://", 6) ? s : s + 6);
    for (size_t k = strlen(text); k > 0 && (text[k - 1] == ' ' || text[k - 1] == '\t' || text[k - 1] == '/'); k--) text[k - 1] = 0;
    char *colon = strrchr(text, ':');
    if (colon && (!strchr(text, ']') || colon > strchr(text, ']'))) {
        *colon = 0;
        snprintf(port, sizeof port, "%s", colon + 1);
    } else
        snprintf(port, sizeof port, "%s", DEFAULT_PORT);
    char *h = text;
    if (*h == '[') h++;
    size_t hn = strlen(h);
    if (hn && h[hn - 1] == ']') h[hn - 1] = 0;
    snprintf(host, sizeof host, "%s", *h ? h : "127.0.0.1");
    snprintf(in->peer, sizeof in->peer, "tcp://%s:%s", host, port);
    char *end;
    long number = strtol(port, &end, 10);
    if (!*port || *end || number < 0 || number > 65535)
        return link_lost(in, call, "target_address '%s': write tcp://HOST:PORT or HOST:PORT (the port a number)", in->address), -1;
    struct addrinfo hints = {0}, *res = NULL;
    hints.ai_family = AF_UNSPEC, hints.ai_socktype = SOCK_STREAM;
    int rc = getaddrinfo(host, port, &hints, &res);
    if (rc) return link_lost(in, call, "cannot resolve %s: %s", host, gai_strerror(rc)), -1;
    char e[128] = "no address";
    for (struct addrinfo *a = res; a; a = a->ai_next) {
        int fd = socket(a->ai_family, a->ai_socktype | SOCK_CLOEXEC, a->ai_protocol);
        if (fd < 0) continue;
        set_timeout(fd, in->timeout_s); /* SO_SNDTIMEO bounds connect() on Linux */
        int r;
        while ((r = connect(fd, a->ai_addr, a->ai_addrlen)) < 0 && errno == EINTR) {}
        if (r == 0) {
            int one = 1;
            setsockopt(fd, IPPROTO_TCP, TCP_NODELAY, &one, sizeof one);
            in->fd = fd;
            freeaddrinfo(res);
            return 0;
        }
        char buf[128];
        if (errno == EINPROGRESS || errno == EAGAIN) snprintf(e, sizeof e, "no answer within %g s", in->timeout_s);
        else snprintf(e, sizeof e, "%s", error_text(errno, buf, sizeof buf));
        close(fd);
    }
    freeaddrinfo(res);
    return link_lost(in, call, "cannot connect: %s", e), -1;
}

/* The token's proof for `nonce`, from TAFF_TARGET_TOKEN_FILE: 1 made, 0 no token, -1 error (*why). */
static int token_proof(const unsigned char nonce[16], unsigned char proof[32], char *why, size_t why_n) {
    const char *path = getenv("TAFF_TARGET_TOKEN_FILE");
    if (!path || !*path) return 0;
    FILE *f = fopen(path, "rb");
    char e[128];
    if (!f) return snprintf(why, why_n, "TAFF_TARGET_TOKEN_FILE=%s: %s", path, error_text(errno, e, sizeof e)), -1;
    unsigned char token[65536];
    size_t n = fread(token, 1, sizeof token, f);
    int bad = ferror(f);
    fclose(f);
    if (bad) return snprintf(why, why_n, "TAFF_TARGET_TOKEN_FILE=%s: read error", path), -1;
    size_t a = 0, b = n; /* bytes.strip(): ASCII whitespace */
    while (a < b && strchr(" \t\n\r\v\f", token[a]) && token[a]) a++;
    while (b > a && strchr(" \t\n\r\v\f", token[b - 1]) && token[b - 1]) b--;
    if (a == b) return snprintf(why, why_n, "TAFF_TARGET_TOKEN_FILE=%s: the token file is empty", path), -1;
    taff_hmac_sha256(token + a, b - a, nonce, 16, proof);
    memset(token, 0, sizeof token);
    return 1;
}

static void hex12(const unsigned char *digest, char out[13]) {
    for (int k = 0; k < 6; k++) snprintf(out + 2 * k, 3, "%02x", digest[k]);
}

/* Greeting, digest, HELLO, INSTANTIATE on the connected in->fd: 0, or -1 (logged, broken). */
static int handshake(Instance *in, const char *call) {
    const unsigned char *d;
    size_t n;
    char why[1024];
    set_timeout(in->fd, in->child ? (in->timeout_s > START_TIMEOUT_S ? in->timeout_s : START_TIMEOUT_S) : in->timeout_s);
    in->hint = in->child ? "" : " (a target serves one client at a time: is another client connected to it?)";
    reply_kind kind = await_reply(in, TL_GREETING, call, &d, &n);
    in->hint = "";
    if (kind == REPLY_REFUSED) return in->broken = 1, -1;
    if (kind != REPLY_OK) return -1;
    set_timeout(in->fd, in->timeout_s);
    /* u8 code, u16 version, 32 B digest, 16 B nonce, u8 token required, text build */
    if (n < 1 + 2 + 32 + 16 + 1 + 2 || 54 + (size_t)get_u16(d + 52) != n)
        return link_lost(in, call, "unreadable greeting (%zu bytes)", n), -1;
    unsigned version = get_u16(d + 1);
    unsigned char nonce[16];
    memcpy(nonce, d + 35, 16);
    int required = d[51];
    snprintf(in->target_build, sizeof in->target_build, "%.*s", (int)get_u16(d + 52), (const char *)d + 54);
    if (version != TL_PROTOCOL_VERSION || memcmp(d + 3, TL_INTERFACE_DIGEST, 32)) {
        char theirs[13], ours[13];
        hex12(d + 3, theirs), hex12(TL_INTERFACE_DIGEST, ours);
        return link_lost(in, call, "the target is another build: target '%s' (protocol %u, interface %s), this FMU '%s' (protocol %d, interface %s)",
                         in->target_build, version, theirs, TAFF_BUILD, TL_PROTOCOL_VERSION, ours), -1;
    }
    unsigned char proof[32] = {0};
    int have = token_proof(nonce, proof, why, sizeof why);
    if (have < 0) return link_lost(in, call, "%s", why), -1;
    if (required && !have)
        return link_lost(in, call, "the target requires a token: set TAFF_TARGET_TOKEN_FILE to the file of its shared secret (its --token-file)"), -1;
    size_t bn = strlen(TAFF_BUILD);
    if (reserve(in, 1 + 2 + 32 + 32 + 2 + bn)) return link_lost(in, call, "out of memory"), -1;
    unsigned char *p = in->sbuf;
    p[0] = TL_HELLO;
    put_u16(p + 1, TL_PROTOCOL_VERSION);
    memcpy(p + 3, TL_INTERFACE_DIGEST, 32);
    memcpy(p + 35, proof, 32);
    put_u16(p + 67, (uint16_t)bn);
    memcpy(p + 69, TAFF_BUILD, bn);
    const unsigned char *r;
    size_t rn;
    fmi2Status st = request(in, 69 + bn, call, 0, &r, &rn);
    if (in->broken) return -1;
    if (!r) return in->broken = 1, -1; /* REFUSED (logged) */
    if (st != fmi2OK) { /* u8 code, u8 status, text reason */
        size_t tn = rn >= 4 ? get_u16(r + 2) : 0;
        if (4 + tn > rn) tn = rn > 4 ? rn - 4 : 0;
        return link_lost(in, call, "the target refused the connection: %.*s", (int)tn, (const char *)r + 4), -1;
    }
    /* INSTANTIATE: text instance name, u8 logging on */
    size_t nn = strlen(in->name);
    if (nn > 65535) nn = 65535;
    if (reserve(in, 4 + nn)) return link_lost(in, call, "out of memory"), -1;
    p = in->sbuf;
    p[0] = TL_INSTANTIATE;
    put_u16(p + 1, (uint16_t)nn);
    memcpy(p + 3, in->name, nn);
    p[3 + nn] = (unsigned char)(in->logging_on != 0);
    st = request(in, 4 + nn, call, 2, &r, NULL);
    if (in->broken) return -1;
    if (st > fmi2Warning) return link_lost(in, call, "INSTANTIATE answered %s", STATUS_NAMES[st]), -1;
    in->linked = 1;
    say_link(in, fmi2OK, MODEL ": linked to the target %s (%s)", in->peer, in->target_build);
    return 0;
}

/* The FMU's own target, linked at instantiate, not wanted (target_address set): FREE, close, reap. */
static void drop_own_target(Instance *in) {
    if (in->linked && !in->broken) {
        char why[256];
        in->sbuf[0] = TL_FREE;
        send_message(in, in->sbuf, 1, why, sizeof why);
    }
    close_link(in);
    reap(in, REAP_TIMEOUT_S);
    in->own_link = 0;
    in->peer[0] = 0;
    say_link(in, fmi2OK, MODEL ": target_address is set: the FMU's own target is stopped unused");
}

/* The link, made if not yet (module comment), and the instance committed to it: 0, or -1 (logged). */
static int ensure_link(Instance *in, const char *call) {
    if (in->broken) {
        say_link(in, fmi2Error, MODEL ": %s: the link to the target %s was lost earlier", call, in->peer);
        return -1;
    }
    if (in->address && *in->address && (in->own_link || in->child)) drop_own_target(in);
    in->committed = 1;
    if (in->linked) return 0;
    if (in->address && *in->address) {
        if (connect_tcp(in, call)) return -1;
    } else if (in->fd < 0) {
        in->broken = 1;
        if (in->resources)
            say_link(in, fmi2Error, MODEL ": %s failed: this FMU carries no target of its own (built link-only, no resources/target/): set "
                     "the parameter target_address (tcp://HOST:PORT of a running `taff target`) before fmi2ExitInitializationMode", call);
        else
            say_link(in, fmi2Error, MODEL ": %s failed: the host gave fmi2Instantiate no file:// resource location, so the FMU's own target "
                     "(resources/target/taff-target) cannot be found: set the parameter target_address (tcp://HOST:PORT of a running "
                     "`taff target`) before fmi2ExitInitializationMode", call);
        return -1;
    }
    return handshake(in, call);
}

/* ------------------------------------------------------------------ FMI: instance */
static char *copy(const char *s) {
    size_t n = strlen(s) + 1;
    char *c = malloc(n);
    if (c) memcpy(c, s, n);
    return c;
}

static int unhex(int c) { return c >= '0' && c <= '9' ? c - '0' : c >= 'a' && c <= 'f' ? c - 'a' + 10 : c >= 'A' && c <= 'F' ? c - 'A' + 10 : -1; }

/* file:///path, file:/path or file://localhost/path (percent-escapes decoded) -> path; NULL if not a file URI. */
static char *uri_path(const char *uri) {
    const char *p;
    if (!strncmp(uri, "file://localhost/", 17)) p = uri + 16;
    else if (!strncmp(uri, "file:///", 8)) p = uri + 7;
    else if (!strncmp(uri, "file:/", 6)) p = uri + 5;
    else return NULL;
    char *out = malloc(strlen(p) + 1), *o = out;
    if (!out) return NULL;
    for (; *p; p++) {
        if (*p == '%' && unhex(p[1]) >= 0 && unhex(p[2]) >= 0) *o++ = (char)(unhex(p[1]) * 16 + unhex(p[2])), p += 2;
        else *o++ = *p;
    }
    while (o > out + 1 && o[-1] == '/') o--;
    *o = 0;
    return out;
}

static void free_instance(Instance *in) {
    if (!in) return;
    close_link(in);
    reap(in, 0.0);
    free(in->name), free(in->resources), free(in->address), free(in->rbuf), free(in->msg), free(in->sbuf), free(in->hist);
    free(in);
}

EXPORT const char *fmi2GetTypesPlatform(void) { return "default"; }
EXPORT const char *fmi2GetVersion(void) { return "2.0"; }

EXPORT fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String guid, fmi2String resourceLocation,
                                     const fmi2CallbackFunctions *functions, fmi2Boolean visible, fmi2Boolean loggingOn) {
    (void)visible;
    Instance *in = calloc(1, sizeof *in);
    if (!in) return NULL;
    in->fd = -1;
    if (functions) in->cb = *functions;
    in->logging_on = loggingOn != 0;
    in->categories = (1u << N_CATEGORIES) - 1;
    in->name = copy(instanceName && *instanceName ? instanceName : MODEL);
    in->address = copy("");
    in->rcap = HEADER + TL_MAX_PACKET_DATA + 4096;
    in->rbuf = malloc(in->rcap);
    in->scap = 1 + 16 + TL_PARAMETERS_BYTES + TL_INPUTS_BYTES + 64;
    in->sbuf = malloc(in->scap);
    in->hist = calloc(HIST_US, sizeof *in->hist);
    if (!in->name || !in->address || !in->rbuf || !in->sbuf || !in->hist) {
        say(in, fmi2Error, MODEL ": fmi2Instantiate failed: out of memory");
        free_instance(in);
        return NULL;
    }
    start_values(in);
    const char *env = getenv("TAFF_LINK_TIMEOUT_S");
    in->timeout_s = DEFAULT_TIMEOUT_S;
    if (env && *env) {
        char *end;
        double t = strtod(env, &end);
        if (*end || !(t > 0) || t > 1e6) say_link(in, fmi2Warning, MODEL ": TAFF_LINK_TIMEOUT_S=%s is not a positive number of seconds: %g s used", env, in->timeout_s);
        else in->timeout_s = t;
    }
    if (fmuType != fmi2CoSimulation) {
        say(in, fmi2Error, MODEL ": fmi2Instantiate failed: this FMU is for Co-Simulation only");
        free_instance(in);
        return NULL;
    }
    if (!guid || strcmp(guid, TAFF_GUID)) {
        say(in, fmi2Error, MODEL ": fmi2Instantiate failed: GUID %s is not this FMU's (%s): the modelDescription.xml and the binary are from different builds",
            guid ? guid : "(null)", TAFF_GUID);
        free_instance(in);
        return NULL;
    }
    in->resources = resourceLocation ? uri_path(resourceLocation) : NULL;
    if (in->resources) {
        size_t n = strlen(in->resources) + sizeof TARGET_RELATIVE;
        char *exe = malloc(n);
        if (!exe) {
            free_instance(in);
            return NULL;
        }
        snprintf(exe, n, "%s%s", in->resources, TARGET_RELATIVE);
        struct stat st;
        int has_target = stat(exe, &st) == 0 && S_ISREG(st.st_mode);
        if (has_target && access(exe, X_OK) != 0) /* unzipped by a host that drops the modes (Python's zipfile does) */
            chmod(exe, st.st_mode | (st.st_mode & 0444) >> 2);
        int failed = has_target && (spawn_target(in, exe) || handshake(in, "fmi2Instantiate"));
        free(exe);
        if (failed) {
            free_instance(in);
            return NULL;
        }
        in->own_link = has_target;
    } else if (resourceLocation && *resourceLocation) {
        say_link(in, fmi2Warning, MODEL ": resource location %s is not a file URI: the FMU's own target cannot be started (target_address needed)",
                 resourceLocation);
    }
    return in;
}

static void log_timing(Instance *in) {
    if (!in->steps) return;
    uint64_t total = in->steps, half = (total + 1) / 2, p99 = (total * 99 + 99) / 100, seen = 0;
    long med = -1, q99 = -1;
    for (long us = 0; us < HIST_US && (med < 0 || q99 < 0); us++) {
        seen += in->hist[us];
        if (med < 0 && seen >= half) med = us;
        if (q99 < 0 && seen >= p99) q99 = us;
    }
    char m[32], q[32];
    if (med < 0) snprintf(m, sizeof m, ">= %d", HIST_US);
    else snprintf(m, sizeof m, "%ld", med);
    if (q99 < 0) snprintf(q, sizeof q, ">= %d", HIST_US);
    else snprintf(q, sizeof q, "%ld", q99);
    say_link(in, fmi2OK, MODEL ": %llu steps: link round trip beyond the flight software's CPU time median %s us, p99 %s us; flight software CPU mean %.1f us",
             (unsigned long long)total, m, q, (double)in->cpu_ns_sum / (double)total / 1e3);
}

EXPORT void fmi2FreeInstance(fmi2Component c) {
    Instance *in = c;
    if (!in) return;
    log_timing(in);
    if (in->linked && !in->broken) {
        char why[256];
        in->sbuf[0] = TL_FREE;
        send_message(in, in->sbuf, 1, why, sizeof why); /* no reply */
    }
    close_link(in);
    reap(in, REAP_TIMEOUT_S);
    free_instance(in);
}

EXPORT fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t n, const fmi2String categories[]) {
    Instance *in = c;
    if (!in) return fmi2Error;
    in->logging_on = loggingOn != 0;
    if (n == 0) {
        in->categories = (1u << N_CATEGORIES) - 1;
        return fmi2OK;
    }
    unsigned mask = 0;
    for (size_t k = 0; k < n; k++) {
        int found = -1;
        for (int j = 0; j < N_CATEGORIES; j++)
            if (categories[k] && !strcmp(categories[k], CATEGORIES[j])) found = j;
        if (found < 0) {
            say(in, fmi2Error, MODEL ": fmi2SetDebugLogging: unknown log category '%s'", categories[k] ? categories[k] : "(null)");
            return fmi2Error;
        }
        mask |= 1u << found;
    }
    in->categories = mask;
    return fmi2OK;
}

EXPORT fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance, fmi2Real startTime,
                                      fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    Instance *in = c;
    (void)toleranceDefined, (void)tolerance;
    if (!in || in->broken) return fmi2Error;
    if (in->phase != INSTANTIATED) {
        say(in, fmi2Error, MODEL ": fmi2SetupExperiment is allowed only after fmi2Instantiate or fmi2Reset");
        return fmi2Error;
    }
    in->start_time = in->time = startTime;
    in->stop_defined = stopTimeDefined != 0;
    in->stop_time = stopTimeDefined ? stopTime : 0.0;
    return fmi2OK;
}

EXPORT fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    Instance *in = c;
    if (!in || in->broken) return fmi2Error;
    if (in->phase != INSTANTIATED) {
        say(in, fmi2Error, MODEL ": fmi2EnterInitializationMode is allowed only after fmi2Instantiate or fmi2Reset");
        return fmi2Error;
    }
    in->phase = INITIALIZATION;
    return fmi2OK;
}

EXPORT fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    Instance *in = c;
    if (!in || in->broken) return fmi2Error;
    if (in->phase != INITIALIZATION) {
        say(in, fmi2Error, MODEL ": fmi2ExitInitializationMode outside initialization mode");
        return fmi2Error;
    }
    if (ensure_link(in, "fmi2ExitInitializationMode")) return fmi2Error;
    /* INITIALIZE: f64 start time, u8 stop time defined, f64 stop time, PARAMETERS, INPUTS */
    unsigned char *p = in->sbuf;
    p[0] = TL_INITIALIZE;
    put_f64(p + 1, in->start_time);
    p[9] = (unsigned char)in->stop_defined;
    put_f64(p + 10, in->stop_time);
    size_t n = 18;
    n += put_block(in, p + n, TL_PARAMETERS_VRS, TL_PARAMETERS_COUNT);
    n += put_block(in, p + n, TL_INPUTS_VRS, TL_INPUTS_COUNT);
    const unsigned char *r;
    fmi2Status st = request(in, n, "fmi2ExitInitializationMode", 2 + TL_OUTPUTS_BYTES, &r, NULL);
    if (in->broken || !r) return fmi2Error;
    get_block(in, r + 2, TL_OUTPUTS_VRS, TL_OUTPUTS_COUNT);
    if (st <= fmi2Warning) in->phase = STEPPING;
    return st;
}

EXPORT fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    Instance *in = c;
    (void)noSetFMUStatePriorToCurrentPoint;
    if (!in || in->broken) return fmi2Error;
    if (in->phase != STEPPING) {
        say(in, fmi2Error, MODEL ": fmi2DoStep before fmi2ExitInitializationMode or after fmi2Terminate");
        return fmi2Error;
    }
    in->time = t;
    unsigned char *p = in->sbuf;
    p[0] = TL_STEP;
    put_f64(p + 1, t);
    put_f64(p + 9, h);
    size_t n = 17 + put_block(in, p + 17, TL_INPUTS_VRS, TL_INPUTS_COUNT);
    const unsigned char *r = NULL;
    double t0 = now_s();
    fmi2Status st = request(in, n, "fmi2DoStep", 2 + 8 + TL_OUTPUTS_BYTES, &r, NULL);
    double wall = now_s() - t0;
    if (in->broken || !r) return fmi2Error;
    uint64_t cpu_ns = get_u64(r + 2);
    get_block(in, r + 10, TL_OUTPUTS_VRS, TL_OUTPUTS_COUNT);
    in->time = t + h;
    double added_us = wall * 1e6 - (double)cpu_ns / 1e3;
    long bin = added_us < 0 ? 0 : (long)added_us;
    if (bin >= HIST_US) in->over++;
    else in->hist[bin]++;
    in->steps++, in->cpu_ns_sum += cpu_ns;
    return st;
}

EXPORT fmi2Status fmi2Terminate(fmi2Component c) {
    Instance *in = c;
    if (!in || in->broken) return fmi2Error;
    fmi2Status st = fmi2OK;
    if (in->linked) {
        const unsigned char *r;
        in->sbuf[0] = TL_TERMINATE;
        st = request(in, 1, "fmi2Terminate", 2, &r, NULL);
        if (in->broken) return fmi2Error;
    }
    in->phase = TERMINATED;
    return st;
}

EXPORT fmi2Status fmi2Reset(fmi2Component c) {
    Instance *in = c;
    if (!in || in->broken) return fmi2Error;
    fmi2Status st = fmi2OK;
    if (in->linked) {
        const unsigned char *r;
        in->sbuf[0] = TL_RESET;
        st = request(in, 1, "fmi2Reset", 2, &r, NULL);
        if (in->broken) return fmi2Error;
    }
    start_values(in); /* target_address stays: it is the link's, and the link stays */
    in->phase = INSTANTIATED;
    in->start_time = in->time = 0.0;
    in->stop_defined = 0;
    return st;
}

/* ------------------------------------------------------------------ FMI: values (local) */
static int check_vr(Instance *in, const char *call, fmi2ValueReference vr, enum tl_type type, int set) {
    static const char *const TYPE_NAMES[] = {"Real", "Integer", "Boolean"};
    if (vr >= TL_N_VARIABLES || TL_VARIABLES[vr].type != type) {
        say(in, fmi2Error, MODEL ": %s: value reference %u is not a %s variable of this FMU", call, vr, TYPE_NAMES[type]);
        return -1;
    }
    if (set && TL_VARIABLES[vr].causality == TL_OUTPUT) {
        say(in, fmi2Error, MODEL ": %s: %s (value reference %u) is an output: it cannot be set", call, TL_VARIABLES[vr].name, vr);
        return -1;
    }
    return 0;
}

#define NULL_CHECK(in, vr, n, v) \
    if (!(in)) return fmi2Error; \
    if ((n) > 0 && (!(vr) || !(v))) return fmi2Error;

EXPORT fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[]) {
    Instance *in = c;
    NULL_CHECK(in, vr, n, v)
    for (size_t k = 0; k < n; k++) {
        if (check_vr(in, "fmi2GetReal", vr[k], TL_REAL, 0)) return fmi2Error;
        v[k] = in->real[vr[k]];
    }
    return in->broken ? fmi2Error : fmi2OK;
}

EXPORT fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer v[]) {
    Instance *in = c;
    NULL_CHECK(in, vr, n, v)
    for (size_t k = 0; k < n; k++) {
        if (check_vr(in, "fmi2GetInteger", vr[k], TL_INTEGER, 0)) return fmi2Error;
        v[k] = in->integer[vr[k]];
    }
    return in->broken ? fmi2Error : fmi2OK;
}

EXPORT fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean v[]) {
    Instance *in = c;
    NULL_CHECK(in, vr, n, v)
    for (size_t k = 0; k < n; k++) {
        if (check_vr(in, "fmi2GetBoolean", vr[k], TL_BOOLEAN, 0)) return fmi2Error;
        v[k] = in->integer[vr[k]];
    }
    return in->broken ? fmi2Error : fmi2OK;
}

EXPORT fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String v[]) {
    Instance *in = c;
    NULL_CHECK(in, vr, n, v)
    for (size_t k = 0; k < n; k++) {
        if (vr[k] != VR_TARGET_ADDRESS) {
            say(in, fmi2Error, MODEL ": fmi2GetString: value reference %u is not a String variable of this FMU", vr[k]);
            return fmi2Error;
        }
        v[k] = in->address;
    }
    return in->broken ? fmi2Error : fmi2OK;
}

EXPORT fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real v[]) {
    Instance *in = c;
    NULL_CHECK(in, vr, n, v)
    if (in->broken) return fmi2Error;
    for (size_t k = 0; k < n; k++) {
        if (check_vr(in, "fmi2SetReal", vr[k], TL_REAL, 1)) return fmi2Error;
        in->real[vr[k]] = v[k];
    }
    return fmi2OK;
}

EXPORT fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer v[]) {
    Instance *in = c;
    NULL_CHECK(in, vr, n, v)
    if (in->broken) return fmi2Error;
    for (size_t k = 0; k < n; k++) {
        if (check_vr(in, "fmi2SetInteger", vr[k], TL_INTEGER, 1)) return fmi2Error;
        in->integer[vr[k]] = v[k];
    }
    return fmi2OK;
}

EXPORT fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean v[]) {
    Instance *in = c;
    NULL_CHECK(in, vr, n, v)
    if (in->broken) return fmi2Error;
    for (size_t k = 0; k < n; k++) {
        if (check_vr(in, "fmi2SetBoolean", vr[k], TL_BOOLEAN, 1)) return fmi2Error;
        in->integer[vr[k]] = v[k] != 0;
    }
    return fmi2OK;
}

EXPORT fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String v[]) {
    Instance *in = c;
    NULL_CHECK(in, vr, n, v)
    if (in->broken) return fmi2Error;
    for (size_t k = 0; k < n; k++) {
        const char *value = v[k] ? v[k] : "";
        if (vr[k] != VR_TARGET_ADDRESS) {
            say(in, fmi2Error, MODEL ": fmi2SetString: value reference %u is not a String variable of this FMU", vr[k]);
            return fmi2Error;
        }
        if (!strcmp(value, in->address)) continue;
        if (in->committed) {
            say(in, fmi2Error, MODEL ": fmi2SetString: target_address cannot change once the link to the target %s is made "
                "(at fmi2ExitInitializationMode)", in->peer);
            return fmi2Error;
        }
        char *s = copy(value);
        if (!s) return fmi2Error;
        free(in->address);
        in->address = s;
    }
    return fmi2OK;
}

/* ------------------------------------------------------------------ FMI: the FMU state, across the link */
static State *new_state(const unsigned char *bytes, size_t n) {
    State *s = malloc(sizeof *s + (n ? n : 1));
    if (!s) return NULL;
    s->magic = STATE_MAGIC, s->n = n;
    if (n) memcpy(s->bytes, bytes, n);
    return s;
}

static int is_state(const void *p) { return p && ((const State *)p)->magic == STATE_MAGIC; }

EXPORT fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    Instance *in = c;
    if (!in || !FMUstate || in->broken) return fmi2Error;
    if (ensure_link(in, "fmi2GetFMUstate")) return fmi2Error;
    const unsigned char *r;
    size_t rn;
    in->sbuf[0] = TL_GET_STATE;
    fmi2Status st = request(in, 1, "fmi2GetFMUstate", 0, &r, &rn);
    if (in->broken || !r) return fmi2Error;
    if (st > fmi2Warning) return st;
    /* u8 code, u8 status, u32 n, n bytes (in the receive or the segment buffer until the next receive) */
    if (rn < 6 || 6 + (size_t)get_u32(r + 2) != rn)
        return link_lost(in, "fmi2GetFMUstate", "unreadable reply: GET_STATE reply of %zu bytes", rn);
    uint32_t n = get_u32(r + 2);
    State *s = new_state(r + 6, n);
    if (!s) {
        say(in, fmi2Error, MODEL ": fmi2GetFMUstate: out of memory (%u bytes)", n);
        return fmi2Error;
    }
    if (*FMUstate) {
        if (is_state(*FMUstate)) ((State *)*FMUstate)->magic = 0, free(*FMUstate);
    }
    *FMUstate = s;
    return st;
}

static fmi2Status set_state(Instance *in, const unsigned char *bytes, size_t n, const char *call) {
    if (ensure_link(in, call)) return fmi2Error;
    if (5 + n > TL_MAX_MESSAGE) {
        say(in, fmi2Error, MODEL ": %s: a state of %zu bytes is above the link's largest message (%d bytes)", call, n, TL_MAX_MESSAGE);
        return fmi2Error;
    }
    if (reserve(in, 5 + n)) return fmi2Error;
    in->sbuf[0] = TL_SET_STATE;
    put_u32(in->sbuf + 1, (uint32_t)n);
    memcpy(in->sbuf + 5, bytes, n);
    const unsigned char *r = NULL;
    fmi2Status st = request(in, 5 + n, call, 2 + TL_PARAMETERS_BYTES + TL_INPUTS_BYTES + TL_OUTPUTS_BYTES, &r, NULL);
    if (in->broken || !r) return fmi2Error;
    size_t at = 2;
    at += get_block(in, r + at, TL_PARAMETERS_VRS, TL_PARAMETERS_COUNT);
    at += get_block(in, r + at, TL_INPUTS_VRS, TL_INPUTS_COUNT);
    get_block(in, r + at, TL_OUTPUTS_VRS, TL_OUTPUTS_COUNT);
    if (st <= fmi2Warning && in->phase == TERMINATED) in->phase = STEPPING; /* steps may follow a restored state */
    return st;
}

EXPORT fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate) {
    Instance *in = c;
    if (!in || in->broken) return fmi2Error;
    if (!is_state(FMUstate)) {
        say(in, fmi2Error, MODEL ": fmi2SetFMUstate: not a state of this FMU");
        return fmi2Error;
    }
    State *s = FMUstate;
    return set_state(in, s->bytes, s->n, "fmi2SetFMUstate");
}

EXPORT fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    (void)c;
    if (!FMUstate) return fmi2OK;
    if (*FMUstate && is_state(*FMUstate)) {
        ((State *)*FMUstate)->magic = 0;
        free(*FMUstate);
    }
    *FMUstate = NULL;
    return fmi2OK;
}

EXPORT fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size) {
    Instance *in = c;
    if (!in || !size || !is_state(FMUstate)) return fmi2Error;
    *size = ((State *)FMUstate)->n;
    return fmi2OK;
}

EXPORT fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte data[], size_t size) {
    Instance *in = c;
    if (!in || !is_state(FMUstate)) return fmi2Error;
    State *s = FMUstate;
    if (size < s->n || (s->n && !data)) {
        say(in, fmi2Error, MODEL ": fmi2SerializeFMUstate: %zu bytes given, the state has %zu", size, s->n);
        return fmi2Error;
    }
    if (s->n) memcpy(data, s->bytes, s->n);
    return fmi2OK;
}

/* The serialized form is the state's bytes as the target gives them (the unit's data-only format,
 * the same as fmus/taff.fmu serializes); whether they are a state of the unit is the target's to
 * say, at fmi2SetFMUstate. */
EXPORT fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size, fmi2FMUstate *FMUstate) {
    Instance *in = c;
    if (!in || !FMUstate || (size && !serializedState)) return fmi2Error;
    State *s = new_state((const unsigned char *)serializedState, size);
    if (!s) return fmi2Error;
    if (*FMUstate && is_state(*FMUstate)) ((State *)*FMUstate)->magic = 0, free(*FMUstate);
    *FMUstate = s;
    return fmi2OK;
}

/* ------------------------------------------------------------------ FMI: what this FMU does not do */
static fmi2Status unsupported(fmi2Component c, const char *call) {
    Instance *in = c;
    if (in) say(in, fmi2Error, MODEL ": %s is not supported by this FMU", call);
    return fmi2Error;
}

EXPORT fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[], size_t nu, const fmi2ValueReference z[],
                                               size_t nz, const fmi2Real dv[], fmi2Real dz[]) {
    (void)u, (void)nu, (void)z, (void)nz, (void)dv, (void)dz;
    return unsupported(c, "fmi2GetDirectionalDerivative");
}
EXPORT fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer order[],
                                              const fmi2Real value[]) {
    (void)vr, (void)n, (void)order, (void)value;
    return unsupported(c, "fmi2SetRealInputDerivatives");
}
EXPORT fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer order[],
                                               fmi2Real value[]) {
    (void)vr, (void)n, (void)order, (void)value;
    return unsupported(c, "fmi2GetRealOutputDerivatives");
}
EXPORT fmi2Status fmi2CancelStep(fmi2Component c) { return unsupported(c, "fmi2CancelStep (asynchronous steps)"); }
EXPORT fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    (void)s, (void)value;
    return unsupported(c, "fmi2GetStatus (asynchronous steps)");
}
EXPORT fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    Instance *in = c;
    if (in && s == fmi2LastSuccessfulTime && value) {
        *value = in->time;
        return fmi2OK;
    }
    return unsupported(c, "fmi2GetRealStatus (but fmi2LastSuccessfulTime)");
}
EXPORT fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value) {
    (void)s, (void)value;
    return unsupported(c, "fmi2GetIntegerStatus");
}
EXPORT fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value) {
    if (c && s == fmi2Terminated && value) {
        *value = 0;
        return fmi2OK;
    }
    return unsupported(c, "fmi2GetBooleanStatus (but fmi2Terminated)");
}
EXPORT fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) {
    (void)s, (void)value;
    return unsupported(c, "fmi2GetStringStatus");
}
