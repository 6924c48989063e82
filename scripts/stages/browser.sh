# The console page and the run report in a real browser: Debian's headless Chromium driven by
# Playwright for Python (no browser download: PLAYWRIGHT_SKIP_BROWSER_DOWNLOAD=1, never
# `playwright install`; the tests launch /usr/bin/chromium). Also checks that the chart
# package the console embeds (crates/console/web/vendor) is byte for byte what
# package-lock.json pins (`npm ci` into node_modules, then cmp).
stage_browser() {
  local t0=$SECONDS venv web
  venv=$(realpath -m "${BROWSER_VENV:-.venv-browser}")
  web=crates/console/web
  export CARGO_TARGET_DIR=${CARGO_TARGET_DIR:-$PWD/target}
  export PLAYWRIGHT_SKIP_BROWSER_DOWNLOAD=1

  if [ ! -x /usr/bin/chromium ]; then
    local sudo=""
    [ "$(id -u)" -eq 0 ] || sudo=sudo
    $sudo apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq --no-install-recommends chromium >/dev/null
  fi
  /usr/bin/chromium --version

  [ -x "$venv/bin/python" ] || python3 -m venv "$venv"
  "$venv/bin/python" -m pip install -q --upgrade pip
  "$venv/bin/python" -m pip install -q -r tests/browser/requirements.txt
  echo "browser: chromium and venv ready in $((SECONDS - t0)) s"

  # The lockfile pins what the binary embeds: a fresh `npm ci` must give the very same bytes.
  (cd "$web" && npm ci --ignore-scripts --no-audit --no-fund --loglevel=error)
  local f
  for f in uPlot.iife.min.js uPlot.min.css; do
    cmp "$web/vendor/$f" "$web/node_modules/uplot/dist/$f" || {
      echo "browser: $web/vendor/$f differs from the locked uplot's dist/$f: copy it again (docs/console.md)" >&2
      return 1
    }
  done
  cmp "$web/vendor/uPlot.LICENSE" "$web/node_modules/uplot/LICENSE" || {
    echo "browser: $web/vendor/uPlot.LICENSE differs from the locked uplot's LICENSE" >&2
    return 1
  }
  echo "browser: vendored uPlot $(node -p "require('./$web/node_modules/uplot/package.json').version") matches package-lock.json"

  # The python stage's build: the test profile shares the test stage's dependency builds.
  cargo build --locked --profile test -p shaketable-controller --bin shaketable
  export SHAKETABLE_BIN="$CARGO_TARGET_DIR/debug/shaketable"
  "$venv/bin/python" -m pytest tests/browser -q -p no:cacheprovider -rA
  echo "browser: stage time $((SECONDS - t0)) s"
}
