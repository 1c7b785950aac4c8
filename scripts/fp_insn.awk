# Functions of an `llvm-objdump -d -C --no-show-raw-insn` listing that compute in floating
# point: one name per FP instruction or FP-helper call (scripts/cross-check.sh fp_check;
# known-answer test in scripts/test_measure_scripts.py). Mapping symbols ($t/$a/$d/$x) do
# not start a function.
#   -v helpers=REGEX  names of the soft-float helpers (a `bl <__name>` to one counts)
#   -v mve=1          thumbv8m.main built for the Cortex-M55: the vector register file is
#                     shared with Helium, whose integer instructions (q registers, .i/.s/.u
#                     types, predication) are not FP, and LLVM parks integers in s/d
#                     registers (vmov/vldr/vstr/vpush/vpop). There a `v*` instruction is FP
#                     when it has an .f16/.f32/.f64 type (other than vmov), is a vcvt*,
#                     touches FPSCR, or is anything but a move/load/store/push/pop of an s or
#                     d register. Without mve every `v*` instruction counts.
/^[0-9a-f]+ <.*>:$/ { if ($0 !~ /<\$[atdx][.0-9]*>:$/) { fn = $0; sub(/^[0-9a-f]+ </, "", fn); sub(/>:$/, "", fn) } next }
{ split($0, f, "\t") }
f[2] ~ /^v[a-z]/ {   # the mnemonic column; f[3] the operands
  if (mve == "") { print fn; next }
  m = f[2]; sub(/[ \t]+$/, "", m)
  if ((m ~ /\.f(16|32|64)/ && m !~ /^vmov/) || m ~ /^vcvt/ || f[3] ~ /fpscr/) { print fn; next }
  if (f[3] ~ /(^|[^a-z0-9_])[sd][0-9]+([^0-9]|$)/ && m !~ /^v(mov|ldr|str|push|pop|ldm|stm)/) { print fn; next }
  next
}
/<__[a-z0-9_]+>/ { if (match($0, /<__[a-z0-9_]+>/)) { h = substr($0, RSTART + 1, RLENGTH - 2); if (h ~ helpers) print fn } }
