/*
 * QEMU TCG plugin: executed guest instructions, for the whole run and between the
 * firmware's stage marks.
 *
 *   qemu-system-arm ... -plugin libinsn_count.so,mark=0xADDR,out=FILE
 *
 * The firmware calls `urs_insn_mark(code)` (firmware/src/probe.rs, never inlined) at every
 * boundary it wants measured; `mark` is that function's address from the ELF's symbol
 * table (bit 0, the Thumb bit, is ignored). When the guest executes the function's first
 * instruction, the plugin reads its first argument register (r0 on Arm, a0 on RISC-V),
 * which holds the code:
 *
 *   1 frame begin, 2 engine created (the run starts), 3 run end,
 *   0x100 + i  stage i begins,  0x200 + i  stage i ends  (i < 64; a stage that runs several
 *   times, like the context once per scale, is summed).
 *
 * Counting is one inline add per translated block of its instruction count (cheap), so a
 * count read at a mark includes the whole block the mark starts: every span is off by the
 * same few instructions of the mark function at either end, which the totals cannot see.
 * FILE gets `key value` lines (see write_report); without `out` they go to QEMU's log.
 *
 * `blocks=BFILE` also writes one line per translated block, `block 0xVADDR INSNS EXECS`
 * (a callback per block execution: several times slower), for a per-function profile of
 * the run (scripts/qemu-insn-count/profile.py maps the addresses to the ELF's symbols),
 * and `stage_block I 0xVADDR INSNS EXECS` for the executions inside stage i (the stage most
 * recently opened and not yet closed), so one stage can be profiled (`profile.py --stage I`).
 */
#include <glib.h>
#include <inttypes.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <qemu-plugin.h>

QEMU_PLUGIN_EXPORT int qemu_plugin_version = QEMU_PLUGIN_VERSION;

#define MAX_STAGES 64

static struct qemu_plugin_scoreboard *counts;
static qemu_plugin_u64 insns;
static uint64_t mark_vaddr;
static int have_mark;
static char *out_path;
static struct qemu_plugin_register *arg_reg;

static uint64_t frame_begin, run_begin, create_insns, run_insns;
static uint64_t stage_begin_at[MAX_STAGES], stage_insns[MAX_STAGES], stage_spans[MAX_STAGES];
static int stage_open[MAX_STAGES], stage_seen[MAX_STAGES];
static uint64_t marks, bad_marks;
static int frame_done;

/* per-block profile (blocks=BFILE) */
struct block {
    uint64_t vaddr;
    uint64_t insns;
    uint64_t execs;
    uint64_t stage_execs[MAX_STAGES];
};
/* open stages, innermost last (stages may nest) */
static int open_stack[MAX_STAGES];
static int open_depth;
static char *blocks_path;
static GHashTable *blocks;

static void on_block_exec(unsigned int vcpu, void *udata)
{
    (void)vcpu;
    struct block *b = udata;
    b->execs++;
    if (open_depth > 0) {
        b->stage_execs[open_stack[open_depth - 1]]++;
    }
}

static uint64_t now(unsigned int vcpu)
{
    return qemu_plugin_u64_get(insns, vcpu);
}

static void on_mark(unsigned int vcpu, void *udata)
{
    (void)udata;
    GByteArray *buf = g_byte_array_new();
    int n = arg_reg ? qemu_plugin_read_register(arg_reg, buf) : -1;
    uint32_t code = 0;
    if (n >= 4) {
        /* both guests are little-endian */
        code = (uint32_t)buf->data[0] | (uint32_t)buf->data[1] << 8 | (uint32_t)buf->data[2] << 16 |
               (uint32_t)buf->data[3] << 24;
    }
    g_byte_array_free(buf, TRUE);
    uint64_t t = now(vcpu);
    marks++;
    if (n < 4) {
        bad_marks++;
        return;
    }
    unsigned int i = code & 0xff;
    if (code == 1) {
        frame_begin = t;
    } else if (code == 2) {
        run_begin = t;
        create_insns += t - frame_begin;
    } else if (code == 3) {
        run_insns += t - run_begin;
        frame_done = 1;
    } else if ((code & ~0xffu) == 0x100 && i < MAX_STAGES && !stage_open[i]) {
        stage_open[i] = 1;
        stage_begin_at[i] = t;
        if (open_depth < MAX_STAGES) {
            open_stack[open_depth++] = (int)i;
        }
    } else if ((code & ~0xffu) == 0x200 && i < MAX_STAGES && stage_open[i]) {
        stage_open[i] = 0;
        stage_seen[i] = 1;
        for (int d = open_depth - 1; d >= 0; d--) {
            if (open_stack[d] == (int)i) {
                memmove(&open_stack[d], &open_stack[d + 1], (size_t)(open_depth - 1 - d) * sizeof open_stack[0]);
                open_depth--;
                break;
            }
        }
        stage_insns[i] += t - stage_begin_at[i];
        stage_spans[i]++;
    } else {
        bad_marks++;
    }
}

static void on_tb_trans(qemu_plugin_id_t id, struct qemu_plugin_tb *tb)
{
    (void)id;
    size_t n = qemu_plugin_tb_n_insns(tb);
    qemu_plugin_register_vcpu_tb_exec_inline_per_vcpu(tb, QEMU_PLUGIN_INLINE_ADD_U64, insns, n);
    if (blocks) {
        /* a block translated again (same start, same length) keeps its entry */
        uint64_t va = qemu_plugin_tb_vaddr(tb);
        uint64_t key = va ^ ((uint64_t)n << 48);
        struct block *b = g_hash_table_lookup(blocks, &key);
        if (!b) {
            b = g_new0(struct block, 1);
            b->vaddr = va;
            b->insns = n;
            uint64_t *k = g_new(uint64_t, 1);
            *k = key;
            g_hash_table_insert(blocks, k, b);
        }
        qemu_plugin_register_vcpu_tb_exec_cb(tb, on_block_exec, QEMU_PLUGIN_CB_NO_REGS, b);
    }
    if (!have_mark) {
        return;
    }
    for (size_t k = 0; k < n; k++) {
        struct qemu_plugin_insn *insn = qemu_plugin_tb_get_insn(tb, k);
        if (qemu_plugin_insn_vaddr(insn) == mark_vaddr) {
            qemu_plugin_register_vcpu_insn_exec_cb(insn, on_mark, QEMU_PLUGIN_CB_R_REGS, NULL);
        }
    }
}

static void on_vcpu_init(qemu_plugin_id_t id, unsigned int vcpu)
{
    (void)id;
    (void)vcpu;
    if (arg_reg) {
        return;
    }
    GArray *regs = qemu_plugin_get_registers();
    for (guint k = 0; regs && k < regs->len; k++) {
        qemu_plugin_reg_descriptor *d = &g_array_index(regs, qemu_plugin_reg_descriptor, k);
        /* first argument register: Arm r0, RISC-V a0 (x10 in some register files) */
        if (!strcmp(d->name, "r0") || !strcmp(d->name, "a0") || !strcmp(d->name, "x10")) {
            arg_reg = d->handle;
            break;
        }
    }
    if (regs) {
        g_array_free(regs, TRUE);
    }
}

static void write_report(GString *s)
{
    uint64_t total = qemu_plugin_u64_sum(insns);
    g_string_append_printf(s, "insn total %" PRIu64 "\n", total);
    g_string_append_printf(s, "insn marks %" PRIu64 "\n", marks);
    g_string_append_printf(s, "insn bad_marks %" PRIu64 "\n", bad_marks);
    g_string_append_printf(s, "insn arg_register %s\n", arg_reg ? "found" : "missing");
    if (frame_done) {
        g_string_append_printf(s, "insn create %" PRIu64 "\n", create_insns);
        g_string_append_printf(s, "insn run %" PRIu64 "\n", run_insns);
    }
    for (int i = 0; i < MAX_STAGES; i++) {
        if (stage_seen[i]) {
            g_string_append_printf(s, "insn stage %d %" PRIu64 " %" PRIu64 "\n", i, stage_insns[i], stage_spans[i]);
        }
    }
}

static void report_at_exit(qemu_plugin_id_t id, void *p)
{
    (void)id;
    (void)p;
    GString *s = g_string_new(NULL);
    write_report(s);
    if (out_path) {
        FILE *f = fopen(out_path, "w");
        if (f) {
            fputs(s->str, f);
            fclose(f);
        } else {
            fprintf(stderr, "insn_count: cannot write %s\n", out_path);
        }
    } else {
        qemu_plugin_outs(s->str);
    }
    g_string_free(s, TRUE);
    if (blocks && blocks_path) {
        FILE *f = fopen(blocks_path, "w");
        if (f) {
            GHashTableIter it;
            gpointer k, v;
            g_hash_table_iter_init(&it, blocks);
            while (g_hash_table_iter_next(&it, &k, &v)) {
                struct block *b = v;
                if (b->execs) {
                    fprintf(f, "block 0x%" PRIx64 " %" PRIu64 " %" PRIu64 "\n", b->vaddr, b->insns, b->execs);
                }
                for (int st = 0; st < MAX_STAGES; st++) {
                    if (b->stage_execs[st]) {
                        fprintf(f, "stage_block %d 0x%" PRIx64 " %" PRIu64 " %" PRIu64 "\n", st, b->vaddr, b->insns,
                                b->stage_execs[st]);
                    }
                }
            }
            fclose(f);
        } else {
            fprintf(stderr, "insn_count: cannot write %s\n", blocks_path);
        }
    }
    qemu_plugin_scoreboard_free(counts);
}

QEMU_PLUGIN_EXPORT int qemu_plugin_install(qemu_plugin_id_t id, const qemu_info_t *info, int argc, char **argv)
{
    (void)info;
    for (int k = 0; k < argc; k++) {
        const char *a = argv[k];
        if (!strncmp(a, "mark=", 5)) {
            char *end = NULL;
            unsigned long long v = strtoull(a + 5, &end, 0);
            if (!end || *end || end == a + 5) {
                fprintf(stderr, "insn_count: bad mark address '%s'\n", a + 5);
                return -1;
            }
            mark_vaddr = v & ~1ull; /* the Thumb bit of an Arm function symbol */
            have_mark = 1;
        } else if (!strncmp(a, "out=", 4)) {
            out_path = g_strdup(a + 4);
        } else if (!strncmp(a, "blocks=", 7)) {
            blocks_path = g_strdup(a + 7);
            blocks = g_hash_table_new_full(g_int64_hash, g_int64_equal, g_free, g_free);
        } else {
            fprintf(stderr, "insn_count: unknown argument '%s' (mark=ADDR, out=FILE, blocks=FILE)\n", a);
            return -1;
        }
    }
    counts = qemu_plugin_scoreboard_new(sizeof(uint64_t));
    insns = qemu_plugin_scoreboard_u64(counts);
    qemu_plugin_register_vcpu_init_cb(id, on_vcpu_init);
    qemu_plugin_register_vcpu_tb_trans_cb(id, on_tb_trans);
    qemu_plugin_register_atexit_cb(id, report_at_exit, NULL);
    return 0;
}
