#!/usr/bin/env bash
# Debian packages ITES Agent needs beside its Python ones:
#   libportaudio2  sounddevice's PortAudio (microphone, speaker)
#   espeak-ng      the light fallback voice
#   tmux           the pseudo-terminal test of the app
# Installs the missing ones with apt-get when it can (root, or sudo without a password);
# otherwise says which are missing and how to install them, and carries on.
set -u
packages=(libportaudio2 espeak-ng tmux)
missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
[ ${#missing[@]} -eq 0 ] && exit 0
if ! command -v apt-get >/dev/null 2>&1; then
  echo "ites setup: apt-get not available; please install: ${missing[*]} (e.g. brew install portaudio espeak-ng tmux)" >&2
  exit 0
fi
sudo=""
if [ "$(id -u)" -ne 0 ]; then
  if command -v sudo >/dev/null 2>&1 && sudo -n true 2>/dev/null; then sudo="sudo -n"; else
    echo "ites setup: not root; please run: sudo apt-get install -y ${missing[*]}" >&2
    exit 0
  fi
fi
echo "ites setup: installing ${missing[*]} with apt-get" >&2
$sudo apt-get update -qq >/dev/null && DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq "${missing[@]}" >/dev/null \
  || echo "ites setup: apt-get failed; please install: ${missing[*]}" >&2
exit 0
