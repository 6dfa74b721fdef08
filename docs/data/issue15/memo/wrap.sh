#!/bin/sh
# The baseline of bench2.txt: 26e508d's release binary (built in a worktree at
# /tmp/base26) with its own tabletop script, which today's engine cannot read.
exec /tmp/base26/target/release/metatamp "$@" --domain /tmp/base26/domains/tabletop.rhai
