# shellcheck shell=bash
# Helpers for scripts/vcan-vm: host packages, the Debian kernel, the cached
# initramfs, and the native (no VM) environment set-up.
# Sourced by scripts/vcan-vm; expects VM_DIR (this folder) and CACHE set.
: "${VM_DIR:?}" "${CACHE:?}"

VM_KERNEL_META=linux-image-amd64
# Host packages the VM path needs (and the commands that prove them installed).
VM_PACKAGES=(qemu-system-x86 busybox-static cpio can-utils iproute2 util-linux
    kmod fbset xz-utils zstd coreutils findutils grep sed dash bash mawk passwd)
VM_PACKAGE_PROBES=(qemu-system-x86_64 cpio candump cansend ip setpriv modinfo
    fbset xz zstd dash bash useradd)

# Modules loaded in the guest, in this order (dependencies are added in front
# automatically from `modinfo -F depends`).  "?" marks optional ones: a
# missing or failing optional module is only reported.
VM_MODULES=(virtio_ring virtio virtio_pci_modern_dev virtio_pci_legacy_dev
    virtio_pci netfs fscache 9pnet 9pnet_virtio 9p
    can can-raw can-dev vcan vfb
)

# Host programs copied into the guest with their shared libraries.  Host
# coreutils etc. win over busybox applets (busybox-static prefers its own
# applets when it execs, e.g. its `ip` cannot create vcan links).
VM_HOST_BINS=(dash bash ip setpriv setsid flock taskset prlimit fbset
    candump cansend cangen canplayer cansequence canbusload cansniffer cangw
    canfdtest log2asc log2long asc2log isotpsend isotprecv isotpdump
    isotpsniffer grep egrep fgrep sed awk mawk find xargs
    useradd groupadd usermod userdel groupdel)
# Libraries a glibc-dynamic Rust binary may want, copied if the host has them.
VM_HOST_LIBS=(ld-linux-x86-64.so.2 libc.so.6 libm.so.6 libgcc_s.so.1
    libpthread.so.0 libdl.so.2 librt.so.1 libutil.so.1 libresolv.so.2
    libz.so.1)

vm_log() { [[ ${VCAN_VM_VERBOSE:-0} == 1 ]] && printf 'vcan-vm: %s\n' "$*" >&2; return 0; }
vm_note() { printf 'vcan-vm: %s\n' "$*" >&2; }
vm_die() { printf 'vcan-vm: error: %s\n' "$*" >&2; exit 125; }

vm_as_root() {
    if [[ $(id -u) == 0 ]]; then "$@"
    elif command -v sudo >/dev/null 2>&1; then sudo "$@"
    else vm_die "need root for: $*"
    fi
}

VM_APT_UPDATED=0
vm_apt_update() {
    [[ $VM_APT_UPDATED == 1 ]] && return 0
    vm_note "apt-get update"
    # Failing third-party lists must not stop us; the Debian ones are enough.
    vm_as_root apt-get update -qq >&2 || vm_note "apt-get update reported errors (continuing)"
    VM_APT_UPDATED=1
}

# Install the host packages if any probe command is missing.
vm_ensure_packages() {
    local missing=0 c
    for c in "${VM_PACKAGE_PROBES[@]}"; do
        command -v "$c" >/dev/null 2>&1 || { missing=1; break; }
    done
    [[ -x /bin/busybox ]] || missing=1
    [[ $missing == 0 ]] && return 0
    vm_note "installing host packages: ${VM_PACKAGES[*]}"
    local apt=(env DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends "${VM_PACKAGES[@]}")
    if ! vm_as_root "${apt[@]}" >&2; then
        vm_apt_update
        vm_as_root "${apt[@]}" >&2 || vm_die "apt-get install failed"
    fi
}

# Print the kernel image package name (linux-image-<version>-amd64).
vm_kernel_package() {
    local k=${VCAN_VM_KERNEL:-}
    if [[ -n $k ]]; then
        [[ $k == linux-image-* ]] || k=linux-image-$k
        [[ $k == *-amd64 ]] || k=$k-amd64
        printf '%s\n' "$k"; return 0
    fi
    if [[ ${VCAN_VM_REFRESH:-0} != 1 && -s $CACHE/kernel-package ]]; then
        cat "$CACHE/kernel-package"; return 0
    fi
    local dep
    dep=$(apt-cache depends "$VM_KERNEL_META" 2>/dev/null |
        awk '$1 == "Depends:" && $2 ~ /^linux-image-[0-9].*-amd64$/ && !f {print $2; f=1}')
    if [[ -z $dep ]]; then
        vm_apt_update
        dep=$(apt-cache depends "$VM_KERNEL_META" 2>/dev/null |
            awk '$1 == "Depends:" && $2 ~ /^linux-image-[0-9].*-amd64$/ && !f {print $2; f=1}')
    fi
    [[ -n $dep ]] || vm_die "cannot find the kernel package ($VM_KERNEL_META has no linux-image-*-amd64 dependency)"
    [[ $dep == *-cloud-* ]] && vm_die "$dep is a -cloud kernel (no CAN); set VCAN_VM_KERNEL"
    printf '%s\n' "$dep" > "$CACHE/kernel-package"
    printf '%s\n' "$dep"
}

vm_norm() { local n=${1##*/}; n=${n%%.ko*}; printf '%s' "${n//-/_}"; }

# Decompress (if needed) module file $1 to $2.
vm_unpack_module() {
    case $1 in
        *.ko) cp "$1" "$2" ;;
        *.ko.xz) xz -dc "$1" > "$2" ;;
        *.ko.zst) zstd -qdc "$1" > "$2" ;;
        *.ko.gz) gzip -dc "$1" > "$2" ;;
        *) vm_die "unknown module format: $1" ;;
    esac
}

# Unpack the ELF vmlinux from bzImage $1 into $2 if it has a PVH entry note:
# QEMU then boots it directly, skipping the firmware's slow real-mode set-up
# and the self-decompression (about 4 s under TCG).
vm_extract_vmlinux() {
    local in=$1 out=$2 off magic tool
    for magic in '\xfd7zXZ\x00:xz' '\x28\xb5\x2f\xfd:zstd' '\x1f\x8b\x08:gzip'; do
        tool=${magic##*:}
        command -v "$tool" >/dev/null 2>&1 || continue
        while IFS=: read -r off _; do
            tail -c +"$((off + 1))" "$in" | "$tool" -dc > "$out" 2>/dev/null
            if [[ $(head -c 4 "$out" | od -An -tx1 | tr -d ' \n') == 7f454c46 ]] &&
                LC_ALL=C grep -qaP '\x04\x00\x00\x00[\x04\x08]\x00\x00\x00\x12\x00\x00\x00Xen\x00' "$out"; then
                return 0
            fi
        done < <(LC_ALL=C grep -obUaP "${magic%:*}" "$in" || true)
    done
    return 1
}

# Download and unpack kernel package $1 into $CACHE/kernel/<pkg>/ (once):
#   vmlinuz, release (uname -r), modules/<name>.ko (decompressed),
#   modules.order (load order: "name required|optional"), modules.dep (for the
#   guest's busybox modprobe), builtin (requested modules that are built in).
# Debian's package ships no modules.dep (depmod runs at install), so the
# dependency closure comes from `modinfo -F depends` of the extracted files.
vm_ensure_kernel() {
    local pkg=$1 kdir=$CACHE/kernel/$1 modset
    modset="modules: ${VM_MODULES[*]} ${VCAN_VM_EXTRA_MODULES:-}"
    if [[ -f $kdir/.complete && $(cat "$kdir/.complete") == "$modset" ]]; then
        if [[ ! -s $kdir/vmlinux && ! -e $kdir/.no-pvh ]]; then
            vm_extract_vmlinux "$kdir/vmlinuz" "$kdir/vmlinux" || { rm -f "$kdir/vmlinux"; touch "$kdir/.no-pvh"; }
        fi
        return 0
    fi
    vm_note "fetching kernel $pkg (once; cached in $kdir)"
    local tmp
    tmp=$(mktemp -d "$CACHE/tmp.kernel.XXXXXX")
    rm -rf "$kdir"; mkdir -p "$kdir/modules"
    # apt's _apt user must be able to write the download directory.
    chmod 0777 "$tmp"
    if ! (cd "$tmp" && apt-get download -q "$pkg" >&2 2>/dev/null); then
        vm_apt_update
        (cd "$tmp" && apt-get download -q "$pkg" >&2) || vm_die "apt-get download $pkg failed"
    fi
    local deb
    deb=$(find "$tmp" -maxdepth 1 -name '*.deb' -print -quit)
    [[ -n $deb ]] || vm_die "no .deb after apt-get download $pkg"
    dpkg-deb --fsys-tarfile "$deb" > "$tmp/data.tar"
    rm -f "$deb"

    # name -> member path, from the listing.
    local -A path builtin
    local line n release='' mroot=''
    while IFS= read -r line; do
        case $line in
            */kernel/*.ko|*/kernel/*.ko.xz|*/kernel/*.ko.zst|*/kernel/*.ko.gz)
                path[$(vm_norm "$line")]=$line ;;
            ./boot/vmlinuz-*) release=${line#./boot/vmlinuz-} ;;
        esac
    done < <(tar -tf "$tmp/data.tar")
    [[ -n $release ]] || vm_die "$pkg has no /boot/vmlinuz-*"
    for mroot in ./lib/modules/"$release" ./usr/lib/modules/"$release"; do
        tar -xf "$tmp/data.tar" -C "$tmp" "$mroot/modules.builtin" 2>/dev/null && break
        mroot=''
    done
    if [[ -n $mroot ]]; then
        while IFS= read -r line; do builtin[$(vm_norm "$line")]=1; done < "$tmp/$mroot/modules.builtin"
    fi
    tar -xf "$tmp/data.tar" -C "$tmp" "./boot/vmlinuz-$release"
    cp "$tmp/boot/vmlinuz-$release" "$kdir/vmlinuz"
    vm_extract_vmlinux "$kdir/vmlinuz" "$kdir/vmlinux" || { rm -f "$kdir/vmlinux"; touch "$kdir/.no-pvh"; }
    printf '%s\n' "$release" > "$kdir/release"
    : > "$kdir/builtin"

    local -a want=()
    local -A opt have depsof
    local w o
    for w in "${VM_MODULES[@]}" ${VCAN_VM_EXTRA_MODULES:-}; do
        o=required
        [[ $w == \?* ]] && { o=optional; w=${w#\?}; }
        n=$(vm_norm "$w")
        if [[ -n ${builtin[$n]:-} ]]; then printf '%s\n' "$n" >> "$kdir/builtin"; continue; fi
        if [[ -z ${path[$n]:-} ]]; then
            [[ $o == optional ]] && { vm_note "optional module $w not in $pkg"; continue; }
            vm_die "module $w is neither a module nor built into $pkg"
        fi
        want+=("$n"); opt[$n]=$o
    done
    # Extract in rounds until every dependency is there.
    local -a todo=("${want[@]}") members next
    local d
    while ((${#todo[@]})); do
        members=(); next=()
        for n in "${todo[@]}"; do
            [[ -n ${have[$n]:-} ]] && continue
            [[ -n ${path[$n]:-} ]] || vm_die "dependency $n not in $pkg"
            have[$n]=1; members+=("${path[$n]}")
        done
        ((${#members[@]})) || break
        tar -xf "$tmp/data.tar" -C "$tmp" "${members[@]}"
        for line in "${members[@]}"; do
            n=$(vm_norm "$line")
            vm_unpack_module "$tmp/$line" "$kdir/modules/$n.ko"
            depsof[$n]=
            for d in $(modinfo -F depends "$kdir/modules/$n.ko" | tr ',' ' '); do
                d=$(vm_norm "$d")
                [[ -n ${builtin[$d]:-} ]] && continue
                depsof[$n]+=" $d"; next+=("$d")
            done
        done
        todo=("${next[@]}")
    done

    # Load order: depth first, dependencies before their users.
    local -A placed
    local -a order=()
    vm__visit() {
        local m=$1 dep
        [[ -n ${placed[$m]:-} ]] && return 0
        placed[$m]=1
        for dep in ${depsof[$m]}; do vm__visit "$dep"; done
        order+=("$m")
    }
    for n in "${want[@]}"; do vm__visit "$n"; done
    for n in "${order[@]}"; do printf '%s %s\n' "$n" "${opt[$n]:-required}"; done > "$kdir/modules.order"
    # modules.dep as depmod writes it: all dependencies, the first-loaded last.
    local -a closure
    vm__closure() {
        local dep
        for dep in ${depsof[$1]}; do
            [[ -n ${placed[$dep]:-} ]] && continue
            placed[$dep]=1; vm__closure "$dep"; closure+=("$dep")
        done
    }
    for n in "${!have[@]}"; do
        placed=(); closure=()
        vm__closure "$n"
        line="vm/$n.ko:"
        for ((d = ${#closure[@]} - 1; d >= 0; d--)); do line+=" vm/${closure[d]}.ko"; done
        printf '%s\n' "$line"
    done | sort > "$kdir/modules.dep"
    rm -rf "$tmp"
    printf '%s\n' "$modset" > "$kdir/.complete"
}

# Copy host file $1 to $ROOT at the same path (following symlinks for content).
vm_copy_file() {
    local src=$1 dst=$ROOT$1
    [[ -e $dst ]] && return 0
    mkdir -p "${dst%/*}"
    cp -L "$src" "$dst"
}

# Copy a host program (name or path) plus everything `ldd` lists.
vm_copy_bin() {
    local p=$1 lib
    if [[ $p != /* ]]; then
        p=$(command -v "$p" 2>/dev/null) || { vm_log "host has no $1, skipped"; return 0; }
    fi
    [[ -f $p ]] || { vm_log "host has no $p, skipped"; return 0; }
    vm_copy_file "$p"
    while IFS= read -r lib; do
        [[ -n $lib ]] && vm_copy_file "$lib"
    done < <(ldd "$p" 2>/dev/null | awk '$2 == "=>" && $3 ~ /^\// {print $3} $1 ~ /^\// {print $1}')
}

# A newc archive with /dev/console and /dev/null (the kernel opens
# /dev/console for PID 1), written directly so that no mknod (root) is needed.
vm_cpio_entry() { # name mode(octal) rdevmajor rdevminor
    local name=$1 len=$((${#1} + 1)) pad
    printf '070701%08X%08X%08X%08X%08X%08X%08X%08X%08X%08X%08X%08X%08X%s\0' \
        "$((RANDOM + 1))" "$((8#$2))" 0 0 1 0 0 0 0 "$3" "$4" "$len" 0 "$name"
    pad=$(((4 - (110 + len) % 4) % 4))
    ((pad)) && head -c "$pad" /dev/zero
    return 0
}
vm_cpio_devnodes() {
    vm_cpio_entry dev/console 020600 5 1
    vm_cpio_entry dev/null 020666 1 3
    vm_cpio_entry TRAILER!!! 0 0 0
}

# Build the cached base initramfs (uncompressed newc cpio) into $1.
vm_build_initramfs() {
    local out=$1 kdir=$2 release
    release=$(cat "$kdir/release")
    ROOT=$(mktemp -d "$CACHE/tmp.root.XXXXXX")
    local d
    for d in bin sbin lib lib64; do
        if [[ -L /$d ]]; then ln -s "$(readlink "/$d")" "$ROOT/$d"; else mkdir -p "$ROOT/$d"; fi
    done
    mkdir -p "$ROOT"/{usr/bin,usr/sbin,usr/lib,usr/lib64,dev,proc,sys,tmp,run,etc,root,home,mnt,vm,etc/vm}
    mkdir -p "$ROOT/lib/modules/$release/vm"
    local b lib
    for b in "${VM_HOST_BINS[@]}" ${VCAN_VM_EXTRA_BINS:-}; do vm_copy_bin "$b"; done
    # coreutils: GNU versions of everything it ships.
    while IFS= read -r b; do
        [[ -f $b && -x $b ]] && vm_copy_bin "$b"
    done < <(dpkg -L coreutils 2>/dev/null | grep -E '^(/usr)?/s?bin/')
    for lib in "${VM_HOST_LIBS[@]}"; do
        for d in /lib64 /lib/x86_64-linux-gnu /usr/lib/x86_64-linux-gnu; do
            [[ -e $d/$lib ]] && { vm_copy_file "$d/$lib"; break; }
        done
    done
    # /bin/sh is dash (not busybox ash, which prefers its own applets).
    ln -sf dash "$ROOT/usr/bin/sh"
    # busybox for everything else (mount, insmod, poweroff, ps, vi, ...).
    cp /bin/busybox "$ROOT/usr/bin/busybox"
    local a
    while IFS= read -r a; do
        a=/${a#/}
        [[ -e $ROOT/usr/bin/${a##*/} || -e $ROOT/usr/sbin/${a##*/} || -L $ROOT$a || -e $ROOT$a ]] && continue
        mkdir -p "$ROOT${a%/*}"
        ln -s /usr/bin/busybox "$ROOT$a"
    done < <(/bin/busybox --list-full)
    install -m 0755 "$VM_DIR/init" "$ROOT/init"
    install -m 0755 "$VM_DIR/bin/as-user" "$ROOT/usr/bin/as-user"
    # The sd_notify(3) receiver for deploy/vm-start-check (the guest has no
    # systemd); std-only Rust, 0.4 MB where socat would bring 7 MB of libraries.
    if command -v rustc >/dev/null 2>&1; then
        rustc --edition 2021 -O -C strip=symbols -o "$ROOT/usr/bin/notify-listen" \
            "$VM_DIR/notify-listen.rs" >&2 || vm_die "rustc $VM_DIR/notify-listen.rs failed"
    else
        vm_note "no rustc: the guest gets no notify-listen (deploy/vm-start-check needs it)"
    fi
    cp "$kdir"/modules/*.ko "$ROOT/lib/modules/$release/vm/"
    cp "$kdir/modules.dep" "$ROOT/lib/modules/$release/modules.dep"
    : > "$ROOT/lib/modules/$release/modules.alias"
    : > "$ROOT/lib/modules/$release/modules.symbols"
    cp "$kdir/modules.order" "$ROOT/etc/vm/modules"
    printf '%s\n' "$release" > "$ROOT/etc/vm/release"
    printf '127.0.0.1\tlocalhost\n::1\tlocalhost ip6-localhost ip6-loopback\n127.0.1.1\tvcan-vm\n' > "$ROOT/etc/hosts"
    printf 'passwd: files\ngroup: files\nshadow: files\nhosts: files\n' > "$ROOT/etc/nsswitch.conf"
    : > "$ROOT/etc/ld.so.conf"
    ldconfig -r "$ROOT" 2>/dev/null || true
    {
        (cd "$ROOT" && find . -print0 | LC_ALL=C sort -z | cpio --null -o -H newc --quiet -R 0:0)
        vm_cpio_devnodes
    } > "$out.tmp"
    mv "$out.tmp" "$out"
    rm -rf "$ROOT"
}

# Cache key of the base initramfs: our guest-side files, the kernel, the host
# package state and the extra binaries.
vm_initramfs_key() {
    local kdir=$1 b
    {
        cat "$VM_DIR/init" "$VM_DIR/bin/as-user" "$VM_DIR/lib.sh" "$VM_DIR/notify-listen.rs"
        rustc --version 2>/dev/null || true
        printf '%s\n' "$kdir" "${VCAN_VM_EXTRA_BINS:-}" "${VCAN_VM_EXTRA_MODULES:-}"
        stat -c '%Y %s' /var/lib/dpkg/status /bin/busybox 2>/dev/null
        for b in ${VCAN_VM_EXTRA_BINS:-}; do
            b=$(command -v "$b" 2>/dev/null || printf '%s' "$b"); stat -L -c '%n %Y %s' "$b" 2>/dev/null
        done
    } | sha256sum | cut -c1-16
}

# Prepare everything; sets VM_KDIR and VM_INITRAMFS.
vm_prepare() {
    mkdir -p "$CACHE"
    exec 9>"$CACHE/.lock"
    flock 9
    vm_ensure_packages
    local pkg key
    pkg=$(vm_kernel_package)
    vm_ensure_kernel "$pkg"
    VM_KDIR=$CACHE/kernel/$pkg
    key=$(vm_initramfs_key "$VM_KDIR")
    VM_INITRAMFS=$CACHE/initramfs-$key.cpio
    if [[ ! -s $VM_INITRAMFS ]]; then
        vm_note "building initramfs (once; $VM_INITRAMFS)"
        vm_build_initramfs "$VM_INITRAMFS" "$VM_KDIR"
        find "$CACHE" -maxdepth 1 -name 'initramfs-*.cpio' ! -path "$VM_INITRAMFS" -delete
    fi
    find "$CACHE" -maxdepth 1 -name 'tmp.*' -mmin +60 -exec rm -rf {} + 2>/dev/null || true
    flock -u 9
    exec 9>&-
}

# --- native path -----------------------------------------------------------

# Can CMD run natively?  As root: the kernel creates a vcan link.  As another
# user: every link in $IFACES already exists (made by root beforehand).
vm_native_vcan() {
    command -v ip >/dev/null 2>&1 || return 1
    if [[ $(id -u) != 0 ]]; then
        local i
        for i in $IFACES; do [[ -e /sys/class/net/$i ]] || return 1; done
        return 0
    fi
    ip link add dev vcantest0 type vcan 2>/dev/null || return 1
    ip link delete dev vcantest0 2>/dev/null || true
    return 0
}

# Same environment as the guest: vcan links up, /dev/fb0 (vfb) group video.
vm_native_setup() {
    local i
    [[ $(id -u) == 0 ]] || return 0
    modprobe can-raw 2>/dev/null || true
    for i in $IFACES; do
        ip link show dev "$i" >/dev/null 2>&1 || ip link add dev "$i" type vcan
        ip link set dev "$i" up
    done
    ip link set dev lo up 2>/dev/null || true
    if [[ ! -e /dev/fb0 ]]; then
        modprobe vfb vfb_enable=1 "videomemorysize=$FB_MEMORY" 2>/dev/null ||
            vm_note "no /dev/fb0 and 'modprobe vfb' failed"
        udevadm settle 2>/dev/null || true
    fi
    if [[ -e /dev/fb0 ]]; then
        chgrp video /dev/fb0 2>/dev/null || chgrp 44 /dev/fb0 || true
        chmod 0660 /dev/fb0 || true
        if [[ -n $FB_MODE ]]; then
            local w h bpp
            IFS=x read -r w h bpp <<< "$FB_MODE"
            fbset -fb /dev/fb0 -g "$w" "$h" "$w" "$h" "$bpp" || vm_note "fbset $FB_MODE failed"
        fi
    fi
    if [[ -n $RUN_USER ]] && ! id -u "$RUN_USER" >/dev/null 2>&1; then
        vm_note "creating host user $RUN_USER (groups: video)"
        useradd --no-create-home --user-group --groups video --shell /bin/sh "$RUN_USER"
    fi
}
