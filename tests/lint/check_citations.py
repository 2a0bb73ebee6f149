#!/usr/bin/env python3
"""check_citations.py - every citation in the repository resolves inside it.

    python3 tests/lint/check_citations.py [REPO_ROOT]

The project documents itself in docs/. A comment, a test or a page cites a
fact as `docs/<file>.md#<anchor>`, where <anchor> is the GitHub slug of a
heading of that file: lower case, spaces turned into '-', every character
other than letters, digits, '-' and '_' dropped, and "-1", "-2", ... added
to repeated headings.

This script reads every tracked text file of the repository (`git ls-files`;
a tree that is not a git checkout is walked instead, without build*/
directories) and fails, listing file:line for each problem, when:

  1. a `docs/<file>.md` it mentions does not exist, or the `#<anchor>` after
     it is not the slug of any heading of that file;
  2. a Markdown file links to a relative path that does not exist, or to an
     anchor (`(#x)`, `(other.md#x)`) that no heading there has;
  3. a file mentions one of the design notes that live outside this
     repository (their names are in OUTSIDE below) or a path into
     ../shared: a person who clones the repository cannot follow those.
     Cite the original source (paper and equation, standard, textbook) or
     a docs/ page instead. This file itself is exempt, since it has to
     name them;
  4. a Markdown file (any tracked *.md) names in backticks a repository
     path that does not exist: `dir/file.ext`, optionally with :line or
     #anchor after it, whose first folder is a top-level folder of the
     repository (or a folder beside the Markdown file; `millsim/...` is a
     public header under include/). Placeholders (NNNN, <x>, *, {x}) and
     build outputs (build*/) are not paths;
  5. a source file of the product (SOURCE_EXTS under SOURCE_DIRS) is not
     named, by its repository path, in docs/architecture.md: the map lists
     every file, so a new file without its line fails here.

Headings are ATX (`## Title`) and setext (a line underlined with === or
---) outside fenced code blocks; `<a id="x">` / `<a name="x">` also define
an anchor. Inline code, emphasis and links in a heading are reduced to
their text before the slug is taken, as GitHub does.

Exit status: 0 when everything resolves, 1 when something does not, 2 when
the repository cannot be read.
"""
import os
import re
import subprocess
import sys

# The design notes kept outside the repository, and the path to them.
OUTSIDE = ("DESIGN.md", "RELIABILITY.md", "STYLE.md", "literature.md",
           "../shared")

# The product's source files, each of which docs/architecture.md names.
SOURCE_DIRS = ("core", "codec", "io", "util", "server", "cli", "job",
               "scripts", "clients")
SOURCE_EXTS = (".c", ".h", ".py", ".sh", ".js", ".cmake")
MAP = "docs/architecture.md"

# A backticked repository path in Markdown: `dir/file.ext` (a :line,
# :a-b or #anchor after it is allowed and dropped).
BACKTICK_RE = re.compile(r"`([^`\s]+)`")
PATH_RE = re.compile(r"^(?:\./)?([\w+-][\w.+-]*(?:/[\w.+-]+)*/[\w+-][\w.+-]*\.[A-Za-z]\w*)"
                     r"(?::\d+(?:-\d+)?)*(?:#[\w-]*)?$")
PLACEHOLDER_RE = re.compile(r"NNNN|XXXX|[<>*{}]")

# docs/<name>.md, optionally #anchor, not as part of a longer path or URL
# (a '../' or './' prefix is allowed: a relative link from another folder).
DOCS_RE = re.compile(
    r"(?:^|(?<=[\s(\[<\"'`=,;:*]))(?:\.\.?/)*docs/"
    r"([\w.-]+(?:/[\w.-]+)*?)\.md(?:#([\w-]*))?")
# Markdown inline links and images: [text](target) / ![alt](target "title").
LINK_RE = re.compile(r"\]\(\s*<?([^()\s<>]+)>?(?:\s+\"[^\"]*\")?\s*\)")
HEADING_RE = re.compile(r"^ {0,3}(#{1,6})(?:[ \t]+(.*?))?[ \t]*$")
FENCE_RE = re.compile(r"^ {0,3}(`{3,}|~{3,})")
HTML_ANCHOR_RE = re.compile(r"<a\s+(?:[^>]*?\s)?(?:id|name)=\"([^\"]+)\"",
                            re.IGNORECASE)


def slug(text):
    """The GitHub anchor of a heading's text."""
    t = re.sub(r"!?\[([^\]]*)\]\([^)]*\)", r"\1", text)  # links -> text
    t = re.sub(r"<[^>]+>", "", t)  # inline HTML
    t = t.strip().lower()
    t = re.sub(r"[^\w\- ]", "", t)  # keeps letters, digits, '_', '-', ' '
    return t.replace(" ", "-")


def markdown_lines(text):
    """(line number, line, inside a fenced code block) for every line."""
    fence = None
    for no, line in enumerate(text.splitlines(), 1):
        m = FENCE_RE.match(line)
        if fence is None and m:
            fence = m.group(1)[0] * len(m.group(1))
            yield no, line, True
            continue
        if fence is not None:
            if m and m.group(1).startswith(fence) and \
                    line.strip().strip(fence[0]) == "":
                fence = None
            yield no, line, True
            continue
        yield no, line, False


def anchors_of(text):
    """Every anchor a Markdown text defines."""
    seen = {}
    out = set()

    def add(title):
        base = slug(title)
        n = seen.get(base, 0)
        seen[base] = n + 1
        out.add(base if n == 0 else "%s-%d" % (base, n))

    prev = None  # previous line, if it could be a setext heading's text
    for _, line, code in markdown_lines(text):
        if code:
            prev = None
            continue
        for a in HTML_ANCHOR_RE.findall(line):
            out.add(a)
        m = HEADING_RE.match(line)
        if m:
            # "## Title ##": the closing run of '#' is not part of it.
            add(re.sub(r"(^|[ \t]+)#+[ \t]*$", "", m.group(2) or ""))
            prev = None
            continue
        if prev is not None and re.match(r"^ {0,3}(=+|-+)[ \t]*$", line):
            add(prev.strip())
            prev = None
            continue
        plain = line.strip()
        para = plain and not plain.startswith(("|", ">", "-", "*", "+")) \
            and not re.match(r"^\d+[.)]\s", plain)
        prev = line if para else None
    return out


def tracked_files(root):
    """Repository-relative paths of the tracked files."""
    try:
        out = subprocess.run(["git", "-C", root, "ls-files", "-z"],
                             check=True, capture_output=True).stdout
        files = [f for f in out.decode("utf-8", "replace").split("\0") if f]
        if files:
            return files
    except (OSError, subprocess.CalledProcessError):
        pass
    files = []
    for d, dirs, names in os.walk(root):
        dirs[:] = [x for x in dirs
                   if x != ".git" and not x.startswith("build")]
        for n in names:
            files.append(os.path.relpath(os.path.join(d, n), root))
    return files


def read_text(path):
    """The file as text, or None for a binary or unreadable file."""
    try:
        with open(path, "rb") as f:
            data = f.read()
    except OSError:
        return None
    if b"\0" in data:
        return None
    return data.decode("utf-8", "replace")


class Checker:
    def __init__(self, root, files=()):
        self.root = root
        self.tracked = set(files)
        self.dirs = {os.path.dirname(f) for f in files}
        for d in list(self.dirs):
            while d:
                d = os.path.dirname(d)
                self.dirs.add(d)
        self.top = {f.split("/", 1)[0] for f in files if "/" in f}
        self.anchor_cache = {}
        self.problems = []  # (kind, "file:line", message)
        self.citations = 0

    def anchors(self, rel):
        """Anchors of a repository file, or None if it does not exist."""
        if rel not in self.anchor_cache:
            text = read_text(os.path.join(self.root, rel))
            self.anchor_cache[rel] = None if text is None else anchors_of(text)
        return self.anchor_cache[rel]

    def problem(self, kind, where, msg):
        self.problems.append((kind, where, msg))

    def check_target(self, where, rel, anchor, shown):
        """rel: repository-relative .md path; anchor may be None."""
        self.citations += 1
        rel = os.path.normpath(rel)
        found = self.anchors(rel)
        if found is None:
            self.problem("broken", where, "%s: no such file %s" % (shown, rel))
        elif anchor is not None and anchor not in found:
            self.problem("broken", where,
                         "%s: %s has no heading whose anchor is \"#%s\""
                         % (shown, rel, anchor))

    def check_file(self, rel, exempt_outside):
        text = read_text(os.path.join(self.root, rel))
        if text is None:
            return
        is_md = rel.endswith(".md")
        here = os.path.dirname(rel)
        if is_md:
            lines = list(markdown_lines(text))
        else:
            lines = [(no, line, False)
                     for no, line in enumerate(text.splitlines(), 1)]
        for no, line, code in lines:
            where = "%s:%d" % (rel, no)
            if not exempt_outside:
                for name in OUTSIDE:
                    if name in line:
                        self.problem(
                            "outside", where,
                            "cites %s, which is not in this repository; "
                            "cite the original source or a "
                            "docs/<file>.md#<anchor>" % name)
            for m in DOCS_RE.finditer(line):
                self.check_target(where, "docs/%s.md" % m.group(1),
                                  m.group(2), m.group(0))
            if not is_md or code:
                continue
            for m in LINK_RE.finditer(line):
                self.check_link(where, here, rel, m.group(1))
            for m in BACKTICK_RE.finditer(line):
                self.check_path(where, here, m.group(1))

    def exists(self, rel):
        """A tracked file or folder (any file, outside a git checkout)."""
        rel = os.path.normpath(rel)
        if self.tracked:
            return rel in self.tracked or rel in self.dirs
        return os.path.exists(os.path.join(self.root, rel))

    def check_path(self, where, here, text):
        """4.: a backticked `dir/file.ext` names an existing file."""
        m = PATH_RE.match(text)
        if m is None or PLACEHOLDER_RE.search(text):
            return
        path = m.group(1)
        first = path.split("/", 1)[0]
        if first.startswith("build") or re.search(r"(^|/)docs/[^/]+\.md$",
                                                  path):
            return  # a build output; a docs/ page is checked as a citation
        beside = os.path.normpath(os.path.join(here, path))
        if first == "millsim":  # a public header, as #include names it
            cands = [os.path.join("include", path)]
        elif first in self.top:
            cands = [path, beside]
        elif here and self.exists(os.path.join(here, first)):
            cands = [beside]
        else:
            return  # not a path of this repository (another project's)
        self.citations += 1
        if not any(self.exists(c) for c in cands):
            self.problem("broken", where, "`%s`: no such file %s"
                         % (text, cands[0]))

    def check_map(self, files):
        """5.: every product source file has its line in the map."""
        text = read_text(os.path.join(self.root, MAP))
        if text is None:
            self.problem("unmapped", MAP, "missing: it lists every source "
                         "file")
            return
        named = set(re.findall(r"[\w./+-]+", text))
        for f in files:
            if f.split("/", 1)[0] in SOURCE_DIRS and \
                    f.endswith(SOURCE_EXTS) and f not in named:
                self.problem("unmapped", f, "not named in %s (add its line "
                             "to the table of its folder)" % MAP)

    def check_link(self, where, here, rel, target):
        if re.match(r"^[a-zA-Z][a-zA-Z0-9+.-]*:", target) or \
                target.startswith("//"):
            return  # http:, mailto:, ...
        path, _, anchor = target.partition("#")
        if re.search(r"(^|/)docs/[^/]+\.md$", path):
            return  # already checked as a docs/ citation
        if path == "":
            self.check_target(where, rel, anchor, target)
            return
        dest = os.path.normpath(os.path.join(here, path))
        if dest.startswith(".."):
            self.problem("broken", where,
                         "%s: points outside the repository" % target)
            return
        if dest.endswith(".md"):
            self.check_target(where, dest, anchor if anchor else None, target)
        elif not os.path.exists(os.path.join(self.root, dest)):
            self.citations += 1
            self.problem("broken", where, "%s: no such file %s"
                         % (target, dest))


def main(argv):
    here = os.path.dirname(os.path.abspath(__file__))
    root = os.path.abspath(argv[1] if len(argv) > 1 else
                           os.path.join(here, "..", ".."))
    if not os.path.isdir(root):
        print("check_citations: %s is not a directory" % root,
              file=sys.stderr)
        return 2
    me = os.path.relpath(os.path.abspath(__file__), root)
    files = sorted(tracked_files(root))
    chk = Checker(root, files)
    for rel in files:
        chk.check_file(rel, exempt_outside=(os.path.normpath(rel) == me))
    chk.check_map(files)

    broken = [p for p in chk.problems if p[0] == "broken"]
    outside = [p for p in chk.problems if p[0] == "outside"]
    unmapped = [p for p in chk.problems if p[0] == "unmapped"]
    if broken:
        print("Citations of docs/ (or Markdown links) that do not resolve:")
        for _, where, msg in broken:
            print("  %s: %s" % (where, msg))
    if outside:
        print("Citations of files outside this repository (%s):"
              % ", ".join(OUTSIDE))
        for _, where, msg in outside:
            print("  %s: %s" % (where, msg))
    if unmapped:
        print("Source files that %s does not name:" % MAP)
        for _, where, msg in unmapped:
            print("  %s: %s" % (where, msg))
    if chk.problems:
        nfiles = len({p[1].rsplit(":", 1)[0] for p in chk.problems})
        print("check_citations: FAIL, %d broken and %d outside citation(s) "
              "in %d file(s), %d source file(s) not in %s"
              % (len(broken), len(outside), nfiles, len(unmapped), MAP))
        return 1
    print("check_citations: ok, %d citation(s) and link(s) in %d file(s) "
          "resolve" % (chk.citations, len(files)))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
