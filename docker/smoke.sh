#!/usr/bin/env bash
# Smoke test of docker/Dockerfile on a machine without a Docker engine or
# registry access (only Debian's archive reachable):
#
#   1. a Debian 12 base image from debootstrap (minbase), imported with
#      `podman import` (the rootfs tarball is cached under /var/cache, so
#      reruns skip debootstrap);
#   2. `podman build --isolation=chroot` of docker/Dockerfile with
#      --build-arg BASE=<that image> (compiles everything, runs ctest);
#   3. the image's ENTRYPOINT run with `buildah run --isolation=chroot
#      --network=host` on a free loopback port; /api/v1/healthz (also through
#      the image's own HEALTHCHECK command), a gridworld run by REST until it
#      succeeds, safetensors weights export checked, SIGTERM, clean exit;
#   4. everything it created is removed (containers, images other than the
#      cached base, temp dirs), also on failure.
#
# Run as root from anywhere: docker/smoke.sh   (takes minutes; not in .ci/run)
# Environment: SPIKEFLY_SMOKE_JOBS (compile jobs, default 2),
#   SPIKEFLY_SMOKE_CACHE (default /var/cache/spikefly-smoke),
#   DEBIAN_MIRROR (default: the bookworm mirror of this machine's own apt
#   sources, /etc/apt/sources.list.d/*.sources or /etc/apt/sources.list; the
#   image gets the same bookworm, -updates and -security sources). No mirror
#   is named here: the machine's configuration is the one that works.
set -euo pipefail

here=$(cd "$(dirname "$0")/.." && pwd)
cache=${SPIKEFLY_SMOKE_CACHE:-/var/cache/spikefly-smoke}
# Prints the machine's apt sources for bookworm, bookworm-updates and
# bookworm-security as deb822 stanzas (from *.sources and sources.list).
host_sources() {
  python3 - <<'PY'
import glob, re
want = {"bookworm", "bookworm-updates", "bookworm-security"}
stanzas = []
for path in sorted(glob.glob("/etc/apt/sources.list.d/*.sources")):
    for block in re.split(r"\n\s*\n", open(path).read()):
        fields = {}
        for line in block.splitlines():
            if line.startswith("#") or ":" not in line or line[0].isspace():
                continue
            k, v = line.split(":", 1)
            fields[k.strip().lower()] = v.strip()
        if fields.get("enabled", "yes").lower() == "no" or "deb" not in fields.get("types", "").split():
            continue
        suites = [x for x in fields.get("suites", "").split() if x in want]
        if suites and fields.get("uris"):
            stanzas.append((fields["uris"].split()[0], suites, fields.get("components", "main")))
for path in ["/etc/apt/sources.list"] + sorted(glob.glob("/etc/apt/sources.list.d/*.list")):
    try:
        lines = open(path).read().splitlines()
    except OSError:
        continue
    for line in lines:
        parts = re.sub(r"\[[^]]*\]", "", line.split("#", 1)[0]).split()
        if len(parts) >= 3 and parts[0] == "deb" and parts[2] in want:
            stanzas.append((parts[1], [parts[2]], " ".join(parts[3:]) or "main"))
for uri, suites, comps in stanzas:
    print("Types: deb\nURIs: %s\nSuites: %s\nComponents: %s\n"
          "Signed-By: /usr/share/keyrings/debian-archive-keyring.gpg\n" % (uri, " ".join(suites), comps))
PY
}
sources=$(host_sources)
# The mirror debootstrap uses: the URI of the stanza that carries bookworm itself.
host_mirror=$(printf '%s\n' "$sources" | awk '/^URIs:/ {u=$2} /^Suites:/ {for (i = 2; i <= NF; i++) if ($i == "bookworm") {print u; exit}}')
mirror=${DEBIAN_MIRROR:-$host_mirror}
jobs=${SPIKEFLY_SMOKE_JOBS:-2}
base_tar=$cache/bookworm-minbase-slim.tar
base_img=localhost/spikefly-smoke-base:bookworm
img=localhost/spikefly-smoke:$$
t0=$(date +%s)

say() { printf '[smoke %4ds] %s\n' $(($(date +%s) - t0)) "$*"; }
die() { say "FAIL: $*"; exit 1; }

[ "$(id -u)" = 0 ] || die "run as root (debootstrap, podman and buildah as root)"
need=()
for c in debootstrap podman buildah curl python3; do command -v "$c" >/dev/null || need+=("$c"); done
if [ ${#need[@]} -gt 0 ]; then
  say "installing ${need[*]} from Debian"
  apt-get update -qq
  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends "${need[@]}" >/dev/null
fi

tmp=$(mktemp -d /tmp/spikefly-smoke.XXXXXX)
ctr=""
server_pid=""
images_before=$(podman images -a -q --no-trunc | sort -u)
containers_before=$(buildah containers -a -q --notruncate 2>/dev/null | sort -u)

cleanup() {
  local rc=$?
  set +e
  if [ -n "$server_pid" ] && kill -0 "$server_pid" 2>/dev/null; then
    kill -TERM "$server_pid"; sleep 2; kill -KILL "$server_pid" 2>/dev/null
  fi
  [ -n "$ctr" ] && buildah rm "$ctr" >/dev/null 2>&1
  # Containers a failed build left behind, then our image and any image the
  # build added (untagged stage images); the cached base stays.
  for c in $(comm -13 <(echo "$containers_before") <(buildah containers -a -q --notruncate 2>/dev/null | sort -u)); do
    buildah rm "$c" >/dev/null 2>&1
  done
  podman rmi -f "$img" >/dev/null 2>&1
  local keep
  keep=$(podman images -q --no-trunc "$base_img" 2>/dev/null)
  for i in $(comm -13 <(echo "$images_before") <(podman images -a -q --no-trunc | sort -u)); do
    [ "$i" = "$keep" ] || podman rmi -f "$i" >/dev/null 2>&1
  done
  rm -rf "$tmp"
  if [ $rc = 0 ]; then say "PASS (total $(($(date +%s) - t0)) s)"; else say "failed (exit $rc); cleaned up"; fi
  exit $rc
}
trap cleanup EXIT
trap 'exit 130' INT TERM

# Trims a rootfs as debian:bookworm-slim is trimmed: no docs (but the
# copyrights), man pages or translations, and dpkg told to leave them out.
slim_rootfs() {
  printf '%s\n' 'path-exclude /usr/share/doc/*' 'path-include /usr/share/doc/*/copyright' \
    'path-exclude /usr/share/man/*' 'path-exclude /usr/share/info/*' 'path-exclude /usr/share/locale/*' \
    'path-exclude /usr/share/lintian/*' >"$1/etc/dpkg/dpkg.cfg.d/docker-slim"
  find "$1/usr/share/doc" -mindepth 1 ! -type d ! -name copyright -delete
  find "$1/usr/share/locale" -mindepth 1 -maxdepth 1 ! -name locale.alias -exec rm -rf {} +
  rm -rf "$1"/usr/share/man/* "$1"/usr/share/info/* "$1"/usr/share/lintian/*
}

# --- 1. base image --------------------------------------------------------
if [ ! -s "$base_tar" ]; then
  [ -n "$mirror" ] || die "no bookworm source in this machine's apt sources; set DEBIAN_MIRROR"
  say "debootstrap bookworm (minbase) from $mirror into the cache"
  mkdir -p "$cache"
  root=$tmp/rootfs
  nice debootstrap --variant=minbase bookworm "$root" "$mirror" >"$tmp/debootstrap.log" 2>&1 \
    || { tail -20 "$tmp/debootstrap.log"; die "debootstrap"; }
  # Like debian:bookworm-slim: the three suites, no package lists, no caches.
  rm -f "$root/etc/apt/sources.list"
  if [ -n "$sources" ]; then
    printf '%s\n' "$sources" >"$root/etc/apt/sources.list.d/debian.sources"
  else
    printf 'Types: deb\nURIs: %s\nSuites: bookworm bookworm-updates\nComponents: main\nSigned-By: %s\n' \
      "$mirror" /usr/share/keyrings/debian-archive-keyring.gpg >"$root/etc/apt/sources.list.d/debian.sources"
  fi
  rm -rf "$root"/var/lib/apt/lists/* "$root"/var/cache/apt/*.bin "$root"/var/cache/apt/archives/*.deb \
         "$root"/var/log/* "$root"/tmp/* "$root"/run/*
  : >"$root/etc/resolv.conf"
  slim_rootfs "$root"
  tar --numeric-owner -C "$root" -cf "$base_tar.part" .
  mv "$base_tar.part" "$base_tar"
  rm -rf "$root"
else
  say "base rootfs from cache: $base_tar"
fi
if ! podman image exists "$base_img"; then
  podman import -q --change 'CMD ["bash"]' "$base_tar" "$base_img" >/dev/null
  images_before=$(printf '%s\n%s\n' "$images_before" "$(podman images -q --no-trunc "$base_img")" | sort -u)
fi
say "base image $base_img"

# --- 2. image build -------------------------------------------------------
say "podman build --isolation=chroot (compile + ctest, $jobs jobs)"
tb=$(date +%s)
if ! nice podman build --isolation=chroot --network=host --pull=never --format docker --layers=false \
      --build-arg BASE="$base_img" --build-arg JOBS="$jobs" \
      -f "$here/docker/Dockerfile" -t "$img" "$here" >"$tmp/build.log" 2>&1; then
  tail -40 "$tmp/build.log"
  die "podman build"
fi
grep -E 'tests passed|tests failed' "$tmp/build.log" | tail -1 | sed 's/^/    ctest: /'
say "built in $(($(date +%s) - tb)) s; image size $(podman images --format '{{.Size}}' "$img") ($(podman image inspect --format '{{.Size}}' "$img") bytes)"

# --- 3. run the image's entrypoint ---------------------------------------
cfg() { podman image inspect --format "{{json .Config.$1}}" "$img"; }
mapfile -t entry < <(cfg Entrypoint | python3 -c 'import json,sys; print("\n".join(json.load(sys.stdin)))')
[ "${entry[0]}" = spikefly ] && [ "${entry[1]}" = serve ] || die "unexpected entrypoint: ${entry[*]}"
say "image config: user $(cfg User), exposed $(cfg ExposedPorts), volumes $(cfg Volumes)"
say "  entrypoint $(cfg Entrypoint) cmd $(cfg Cmd)"
# podman keeps a docker-format image's HEALTHCHECK beside Config, not in it.
health=$(podman image inspect "$img" | python3 -c '
import json,sys; d=json.load(sys.stdin)[0]; print(json.dumps(d.get("Healthcheck") or d["Config"].get("Healthcheck")))')
echo "$health" | grep -q /api/v1/healthz || die "no HEALTHCHECK on /api/v1/healthz: $health"

port=$(python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1",0)); print(s.getsockname()[1])')
ctr=$(buildah from --pull-never "$img")
# The image's CMD is "--host 0.0.0.0 --port 8080"; here loopback and a free port.
say "buildah run --isolation=chroot --network=host: ${entry[*]} --host 127.0.0.1 --port $port"
buildah run --isolation=chroot --network=host "$ctr" -- "${entry[@]}" --host 127.0.0.1 --port "$port" \
  >"$tmp/server.log" 2>&1 &
server_pid=$!
P=http://127.0.0.1:$port
for _ in $(seq 1 100); do
  curl -fsS "$P/api/v1/healthz" >"$tmp/healthz" 2>/dev/null && break
  kill -0 "$server_pid" 2>/dev/null || { cat "$tmp/server.log"; die "server exited"; }
  sleep 0.2
done
curl -fsS "$P/api/v1/healthz" >/dev/null || { cat "$tmp/server.log"; die "healthz never answered"; }
say "healthz: $(head -c 200 "$tmp/healthz")"
# The image's HEALTHCHECK command, inside the container, pointed at our port.
mapfile -t hc < <(echo "$health" | python3 -c '
import json,sys; t=json.load(sys.stdin)["Test"]; assert t[0]=="CMD", t
print("\n".join(a.replace(":8080/", ":'"$port"'/") for a in t[1:]))')
buildah run --isolation=chroot --network=host "$ctr" -- "${hc[@]}" || die "HEALTHCHECK command failed"
say "HEALTHCHECK command (${hc[*]}) ok inside the container"
curl -fsS "$P/" | grep -qi '<html' || die "dashboard / not served"
say "dashboard / served"

code=$(curl -sS -o "$tmp/create.json" -D "$tmp/create.hdr" -w '%{http_code}' -X POST "$P/api/v1/runs" \
  -H 'Content-Type: application/json' \
  -d '{"scenario":"gridworld","seed":1,"budget":{"iterations":200}}')
[ "$code" = 201 ] || { cat "$tmp/create.json"; die "POST /api/v1/runs gave $code"; }
id=$(python3 -c 'import json,sys; print(json.load(open(sys.argv[1]))["id"])' "$tmp/create.json")
say "run created: $id ($(grep -i '^location:' "$tmp/create.hdr" | tr -d '\r'))"
status=""
for _ in $(seq 1 600); do
  curl -fsS "$P/api/v1/runs/$id" >"$tmp/run.json"
  status=$(python3 -c 'import json,sys; print(json.load(open(sys.argv[1]))["status"])' "$tmp/run.json")
  case "$status" in succeeded|failed|stopped|interrupted) break ;; esac
  sleep 0.2
done
[ "$status" = succeeded ] || { cat "$tmp/run.json"; die "run ended as '$status'"; }
say "run $status: $(python3 -c '
import json,sys; r=json.load(open(sys.argv[1])); print(json.dumps({k: r[k] for k in ("progress","summary") if k in r})[:300])' "$tmp/run.json")"

curl -fsS "$P/api/v1/runs/$id/weights?format=safetensors" -o "$tmp/w.safetensors"
python3 - "$tmp/w.safetensors" <<'EOF' || die "safetensors export malformed"
import json, struct, sys
b = open(sys.argv[1], "rb").read()
n = struct.unpack("<Q", b[:8])[0]
assert 2 <= n <= len(b) - 8, f"header length {n} of a {len(b)}-byte file"
h = json.loads(b[8:8 + n])
meta = h.pop("__metadata__")
assert "lif" in meta, meta.keys()
data = len(b) - 8 - n
end = 0
for name, t in h.items():
    assert t["dtype"] == "F32", (name, t)
    lo, hi = t["data_offsets"]
    count = 1
    for d in t["shape"]:
        count *= d
    assert hi - lo == 4 * count and hi <= data, (name, t, data)
    end = max(end, hi)
assert end == data, (end, data)
print(f"    safetensors: {len(b)} bytes, header {n} bytes, tensors "
      + ", ".join(f"{k}{v['shape']}" for k, v in h.items())
      + f"; metadata keys {sorted(meta)}")
EOF

say "SIGTERM to the server"
spk=""
for _ in $(seq 1 20); do
  # buildah's chroot runtime runs the entrypoint as a descendant process.
  spk=$(python3 - "$server_pid" <<'EOF'
import os, sys
kids = {}
for p in os.listdir("/proc"):
    if p.isdigit():
        try:
            f = open(f"/proc/{p}/stat").read()
        except OSError:
            continue
        comm = f[f.index("(") + 1:f.rindex(")")]
        kids.setdefault(int(f[f.rindex(")") + 2:].split()[1]), []).append((int(p), comm))
todo = [int(sys.argv[1])]
while todo:
    for pid, comm in kids.get(todo.pop(), []):
        if comm == "spikefly":
            print(pid); sys.exit()
        todo.append(pid)
EOF
)
  [ -n "$spk" ] && break; sleep 0.1
done
[ -n "$spk" ] || die "no spikefly process under buildah run"
kill -TERM "$spk"
for _ in $(seq 1 100); do kill -0 "$server_pid" 2>/dev/null || break; sleep 0.1; done
kill -0 "$server_pid" 2>/dev/null && die "server still running 10 s after SIGTERM"
wait "$server_pid" && rc=0 || rc=$?
server_pid=""
[ $rc = 0 ] || { tail -20 "$tmp/server.log"; die "server exited with $rc"; }
say "server exited 0; log tail:"
tail -3 "$tmp/server.log" | sed 's/^/    /'
buildah run --isolation=chroot "$ctr" -- ls -ln "/data/$id" | sed 's/^/    \/data: /'
