# Sourced by users, scripts/run and scripts/test: create the project's virtual environment in .venv,
# install the pinned Python dependencies into it (only when scripts/requirements.txt changed) and
# acados into .venv/acados (only when scripts/requirements-acados.txt changed), and set PY to its
# python. It leaves the caller's shell options alone (a user's interactive shell must not inherit
# errexit), so every step checks its own failure and the file returns non-zero on one.
_arm_nmpc_venv() {
  local root venv req stamp want
  root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)" || return 1
  venv="$root/.venv"
  req="$root/scripts/requirements.txt"
  if [ ! -x "$venv/bin/python" ]; then
    python3 -m venv "$venv" || return 1
  fi
  stamp="$venv/.requirements.sha256"
  want="$(sha256sum "$req" | cut -d' ' -f1)" || return 1
  if [ "$(cat "$stamp" 2>/dev/null)" != "$want" ]; then
    "$venv/bin/python" -m pip install --quiet --disable-pip-version-check --upgrade pip || return 1
    "$venv/bin/python" -m pip install --quiet --disable-pip-version-check -r "$req" || return 1
    echo "$want" > "$stamp" || return 1
  fi
  # The acados peer in its own directory, whose casadi must not replace requirements.txt's.
  req="$root/scripts/requirements-acados.txt"
  stamp="$venv/acados/.requirements.sha256"
  want="$(sha256sum "$req" | cut -d' ' -f1)" || return 1
  if [ "$(cat "$stamp" 2>/dev/null)" != "$want" ]; then
    rm -rf "$venv/acados" || return 1
    "$venv/bin/python" -m pip install --quiet --disable-pip-version-check --no-deps \
      --target "$venv/acados" -r "$req" || return 1
    echo "$want" > "$stamp" || return 1
  fi
  PY="$venv/bin/python"
}
if _arm_nmpc_venv; then
  unset -f _arm_nmpc_venv
  export MPLBACKEND=Agg
else
  unset -f _arm_nmpc_venv
  echo "scripts/venv.sh: setting up .venv failed" >&2
  return 1 2>/dev/null || exit 1
fi
