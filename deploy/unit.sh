# shellcheck shell=bash
# A reader for systemd unit files, shared by deploy/install, deploy/check-unit
# and deploy/vm-start-check (sourced; bash).  It follows systemd.syntax(7) as
# far as these scripts need: [Section] headers, KEY=VALUE with the blanks
# around `=` and at both ends dropped, whole-line comments (# or ;), a
# trailing backslash continuing the line (comment lines inside are skipped).
# Drop-ins and specifiers (%n, ...) are not handled.

# unit_load FILE: reads FILE into UNIT_SECTION[], UNIT_KEY[], UNIT_VALUE[]
# (every assignment, in file order).  Returns 1 if FILE cannot be read.
unit_load() {
    local file=$1 raw line section='' pending='' have_pending=0
    UNIT_SECTION=() UNIT_KEY=() UNIT_VALUE=()
    [[ -r $file && -f $file ]] || return 1
    while IFS= read -r raw || [[ -n $raw ]]; do
        raw=${raw%$'\r'}
        if ((have_pending)); then
            [[ $raw =~ ^[[:space:]]*[#\;] ]] && continue
            line=$pending$raw
            have_pending=0
        else
            line=$raw
            [[ $line =~ ^[[:space:]]*$ || $line =~ ^[[:space:]]*[#\;] ]] && continue
            if [[ $line =~ ^[[:space:]]*\[([^]]*)\][[:space:]]*$ ]]; then
                section=${BASH_REMATCH[1]}
                continue
            fi
        fi
        if [[ $line == *\\ ]]; then
            pending="${line%\\} "
            have_pending=1
            continue
        fi
        unit__add "$section" "$line"
    done < "$file"
    ((!have_pending)) || unit__add "$section" "$pending"
    return 0
}

unit__add() {
    local key value
    [[ $2 == *=* ]] || return 0
    key=${2%%=*}
    value=${2#*=}
    key=${key#"${key%%[![:space:]]*}"}
    key=${key%"${key##*[![:space:]]}"}
    value=${value#"${value%%[![:space:]]*}"}
    value=${value%"${value##*[![:space:]]}"}
    UNIT_SECTION+=("$1")
    UNIT_KEY+=("$key")
    UNIT_VALUE+=("$value")
}

# unit_has SECTION KEY: true if KEY is assigned at all (even to "").
unit_has() {
    local i
    for i in "${!UNIT_KEY[@]}"; do
        [[ ${UNIT_SECTION[i]} == "$1" && ${UNIT_KEY[i]} == "$2" ]] && return 0
    done
    return 1
}

# unit_get SECTION KEY: prints the last value of KEY (a single-valued
# setting: the last assignment wins, "" resets it to the default).
# Returns 1 if KEY is not assigned or its last assignment is empty.
unit_get() {
    local i found=''
    for i in "${!UNIT_KEY[@]}"; do
        [[ ${UNIT_SECTION[i]} == "$1" && ${UNIT_KEY[i]} == "$2" ]] && found=${UNIT_VALUE[i]}
    done
    [[ -n $found ]] || return 1
    printf '%s\n' "$found"
}

# unit_list SECTION KEY: prints the words of a list setting, as systemd
# combines its assignments: each one adds its words, an empty one clears
# the list.  Returns 1 if KEY is not assigned at all.
unit_list() {
    local i words=() w
    unit_has "$1" "$2" || return 1
    for i in "${!UNIT_KEY[@]}"; do
        [[ ${UNIT_SECTION[i]} == "$1" && ${UNIT_KEY[i]} == "$2" ]] || continue
        if [[ -z ${UNIT_VALUE[i]} ]]; then
            words=()
        else
            read -ra w <<< "${UNIT_VALUE[i]}"
            words+=("${w[@]}")
        fi
    done
    ((${#words[@]} == 0)) || printf '%s\n' "${words[@]}"
    return 0
}

# unit_bool VALUE: true for systemd's yes/true/on/1.
unit_bool() {
    case ${1,,} in yes|true|on|1) return 0 ;; *) return 1 ;; esac
}

# unit_usec SPAN: prints a systemd time span ("2s", "500ms", "1min 30s", a
# bare number is seconds) in microseconds.  Returns 1 for 0, "infinity" or
# anything it cannot read.
unit_usec() {
    local span=${1// /} total=0 n unit mult
    [[ -n $span && $span != infinity ]] || return 1
    [[ $span =~ ^[0-9]+(\.[0-9]+)?$ ]] && span+=s
    while [[ -n $span ]]; do
        [[ $span =~ ^([0-9]+)([a-z]*)(.*)$ ]] || return 1
        n=${BASH_REMATCH[1]} unit=${BASH_REMATCH[2]} span=${BASH_REMATCH[3]}
        case $unit in
            us|usec) mult=1 ;;
            ms|msec) mult=1000 ;;
            s|sec|second|seconds|'') mult=1000000 ;;
            m|min|minute|minutes) mult=60000000 ;;
            h|hr|hour|hours) mult=3600000000 ;;
            *) return 1 ;;
        esac
        total=$((total + 10#$n * mult))
    done
    ((total > 0)) || return 1
    printf '%s\n' "$total"
}

# unit_bytes SIZE: prints a size ("64M", "1G", "65536"; K/M/G/T are powers of
# 1024, as systemd reads them) in bytes.  Returns 1 for "infinity", a
# percentage or anything it cannot read.
unit_bytes() {
    local n suffix
    [[ $1 =~ ^([0-9]+)([KMGT]?)$ ]] || return 1
    n=${BASH_REMATCH[1]} suffix=${BASH_REMATCH[2]}
    case $suffix in
        '') printf '%s\n' "$((10#$n))" ;;
        K) printf '%s\n' "$((10#$n << 10))" ;;
        M) printf '%s\n' "$((10#$n << 20))" ;;
        G) printf '%s\n' "$((10#$n << 30))" ;;
        T) printf '%s\n' "$((10#$n << 40))" ;;
    esac
}

# unit_exec_words COMMAND [MAINPID]: splits an Exec*= command line into
# UNIT_EXEC[] (the program and its arguments), dropping systemd's prefixes
# (-@:+!).  $MAINPID and ${MAINPID} become MAINPID if given.  Returns 1 for
# what plain word splitting would get wrong: quotes, backslashes, other
# variables, specifiers (%), or ";" between commands.
unit_exec_words() {
    local cmd=$1
    while [[ $cmd == [-@:+!]* ]]; do cmd=${cmd:1}; done
    if [[ -n ${2:-} ]]; then
        # shellcheck disable=SC2016  # the literal text $MAINPID
        cmd=${cmd//'${MAINPID}'/$2}
        # shellcheck disable=SC2016
        cmd=${cmd//'$MAINPID'/$2}
    fi
    [[ $cmd != *[\"\'\\\$%\;]* ]] || return 1
    read -ra UNIT_EXEC <<< "$cmd"
    ((${#UNIT_EXEC[@]})) || return 1
    [[ ${UNIT_EXEC[0]} == /* ]] || return 1
}

# unit_exec_option WORD: prints the value after WORD (e.g. --config) in
# UNIT_EXEC[] (as "WORD VALUE" or "WORD=VALUE").  Returns 1 if absent.
unit_exec_option() {
    local i
    for ((i = 1; i < ${#UNIT_EXEC[@]}; i++)); do
        if [[ ${UNIT_EXEC[i]} == "$1" ]] && ((i + 1 < ${#UNIT_EXEC[@]})); then
            printf '%s\n' "${UNIT_EXEC[i + 1]}"
            return 0
        fi
        if [[ ${UNIT_EXEC[i]} == "$1="* ]]; then
            printf '%s\n' "${UNIT_EXEC[i]#*=}"
            return 0
        fi
    done
    return 1
}
