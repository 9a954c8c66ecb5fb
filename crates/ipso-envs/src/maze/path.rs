//! Grid routes between free cells: BFS distances and shortest paths (4-connected moves), the
//! maze's diameter, and enumeration of alternative near-shortest routes (for varied
//! demonstrations).

use std::collections::VecDeque;

use super::layout::{Cell, MazeLayout};

/// Grid distances (number of 4-connected moves) from `from` to every cell; `None` for walls
/// and unreachable cells. Indexed row-major (`row * cols + col`).
pub fn bfs_distances(layout: &MazeLayout, from: Cell) -> Vec<Option<usize>> {
    bfs_distances_avoiding(layout, from, &[])
}

/// [`bfs_distances`] with the `blocked` cells treated as walls.
pub fn bfs_distances_avoiding(
    layout: &MazeLayout,
    from: Cell,
    blocked: &[Cell],
) -> Vec<Option<usize>> {
    let cols = layout.cols();
    let mut dist = vec![None; layout.rows() * cols];
    if !layout.is_free(from) || blocked.contains(&from) {
        return dist;
    }
    dist[from.0 * cols + from.1] = Some(0);
    let mut queue = VecDeque::from([from]);
    while let Some(cell) = queue.pop_front() {
        let d = dist[cell.0 * cols + cell.1].unwrap_or(0);
        for n in layout.free_neighbours(cell) {
            if blocked.contains(&n) {
                continue;
            }
            let slot = &mut dist[n.0 * cols + n.1];
            if slot.is_none() {
                *slot = Some(d + 1);
                queue.push_back(n);
            }
        }
    }
    dist
}

/// True when `to` can be reached from `from` through free cells other than `blocked`.
pub fn reachable_avoiding(layout: &MazeLayout, from: Cell, to: Cell, blocked: &[Cell]) -> bool {
    layout.is_free(to)
        && bfs_distances_avoiding(layout, from, blocked)[to.0 * layout.cols() + to.1].is_some()
}

/// A shortest route from `from` to `to`, both included, or `None` if either is not a free
/// cell. Ties are broken by the fixed neighbour order (up, down, left, right).
pub fn shortest_path(layout: &MazeLayout, from: Cell, to: Cell) -> Option<Vec<Cell>> {
    if !layout.is_free(from) || !layout.is_free(to) {
        return None;
    }
    let cols = layout.cols();
    let dist = bfs_distances(layout, to);
    dist[from.0 * cols + from.1]?;
    let mut path = vec![from];
    let mut cur = from;
    while cur != to {
        let d = dist[cur.0 * cols + cur.1]?;
        cur = layout
            .free_neighbours(cur)
            .find(|n| dist[n.0 * cols + n.1] == Some(d.wrapping_sub(1)))?;
        path.push(cur);
    }
    Some(path)
}

/// The longest shortest route between two free cells, in moves.
pub fn diameter(layout: &MazeLayout) -> usize {
    layout
        .free_cells()
        .into_iter()
        .map(|c| {
            bfs_distances(layout, c)
                .into_iter()
                .flatten()
                .max()
                .unwrap_or(0)
        })
        .max()
        .unwrap_or(0)
}

/// Simple routes (no cell twice) from `from` to `to` with at most `slack` more moves than the
/// shortest, shortest first (then in a fixed order), at most `max_routes` of them. The search
/// is pruned by the BFS distance to the goal and capped in work, so open areas stay cheap.
pub fn near_shortest_routes(
    layout: &MazeLayout,
    from: Cell,
    to: Cell,
    slack: usize,
    max_routes: usize,
) -> Vec<Vec<Cell>> {
    const MAX_EXPANSIONS: usize = 200_000;
    if !layout.is_free(from) || !layout.is_free(to) || max_routes == 0 {
        return Vec::new();
    }
    let cols = layout.cols();
    let dist = bfs_distances(layout, to);
    let Some(shortest) = dist[from.0 * cols + from.1] else {
        return Vec::new();
    };
    let bound = shortest + slack;
    let mut routes = Vec::new();
    let mut on_path = vec![false; dist.len()];
    let mut path = vec![from];
    on_path[from.0 * cols + from.1] = true;
    let mut expansions = 0;
    // Iterative DFS: the stack holds, per depth, the neighbours still to try.
    let mut stack: Vec<Vec<Cell>> = vec![ordered_neighbours(layout, from, &dist)];
    while let Some(todo) = stack.last_mut() {
        if routes.len() >= max_routes || expansions >= MAX_EXPANSIONS {
            break;
        }
        let Some(next) = todo.pop() else {
            stack.pop();
            if let Some(c) = path.pop() {
                on_path[c.0 * cols + c.1] = false;
            }
            continue;
        };
        expansions += 1;
        let idx = next.0 * cols + next.1;
        let moves = path.len(); // moves after stepping onto `next`
        if on_path[idx] || dist[idx].is_none_or(|d| moves + d > bound) {
            continue;
        }
        if next == to {
            let mut route = path.clone();
            route.push(next);
            routes.push(route);
            continue;
        }
        path.push(next);
        on_path[idx] = true;
        stack.push(ordered_neighbours(layout, next, &dist));
    }
    routes.sort_by_key(Vec::len);
    routes
}

/// Free neighbours ordered so that the one nearest the goal is popped first.
fn ordered_neighbours(layout: &MazeLayout, cell: Cell, dist: &[Option<usize>]) -> Vec<Cell> {
    let cols = layout.cols();
    let mut ns: Vec<Cell> = layout.free_neighbours(cell).collect();
    ns.sort_by_key(|n| std::cmp::Reverse(dist[n.0 * cols + n.1].unwrap_or(usize::MAX)));
    ns
}

#[cfg(test)]
mod tests {
    use super::*;

    fn is_valid_route(layout: &MazeLayout, route: &[Cell], from: Cell, to: Cell) -> bool {
        let steps_ok = route
            .windows(2)
            .all(|w| w[0].0.abs_diff(w[1].0) + w[0].1.abs_diff(w[1].1) == 1);
        let mut seen = route.to_vec();
        seen.sort();
        seen.dedup();
        route.first() == Some(&from)
            && route.last() == Some(&to)
            && steps_ok
            && route.iter().all(|&c| layout.is_free(c))
            && seen.len() == route.len()
    }

    #[test]
    fn umaze_shortest_path_by_hand() {
        let u = MazeLayout::umaze();
        let p = shortest_path(&u, (1, 1), (3, 1)).unwrap();
        assert_eq!(
            p,
            vec![(1, 1), (1, 2), (1, 3), (2, 3), (3, 3), (3, 2), (3, 1)]
        );
        assert_eq!(shortest_path(&u, (2, 3), (2, 3)).unwrap(), vec![(2, 3)]);
        assert!(shortest_path(&u, (2, 2), (1, 1)).is_none()); // (2,2) is a wall
        assert_eq!(diameter(&u), 6);
        // No alternative in a U: one route whatever the slack.
        assert_eq!(near_shortest_routes(&u, (1, 1), (3, 1), 6, 10).len(), 1);
    }

    #[test]
    fn a_blocked_corridor_cell_cuts_the_u_but_a_loop_routes_around() {
        let u = MazeLayout::umaze();
        // The U has one route: blocking its bend disconnects the ends.
        assert!(reachable_avoiding(&u, (1, 1), (3, 1), &[]));
        assert!(!reachable_avoiding(&u, (1, 1), (3, 1), &[(2, 3)]));
        assert!(!reachable_avoiding(&u, (1, 1), (3, 1), &[(1, 1)]));
        // The large maze's top-left loop: (1,1)-(1,4)-(3,4)-(3,1)-(1,1) survives one cut.
        let l = MazeLayout::large();
        assert!(reachable_avoiding(&l, (1, 1), (3, 4), &[(1, 2)]));
        assert!(!reachable_avoiding(&l, (1, 1), (3, 4), &[(1, 2), (2, 1)]));
        assert_eq!(
            bfs_distances_avoiding(&l, (1, 1), &[(1, 2)])[3 * l.cols() + 4],
            Some(5),
            "down and around: (2,1) (3,1) (3,2) (3,3) (3,4)"
        );
    }

    #[test]
    fn large_maze_routes_are_valid_and_within_slack() {
        let l = MazeLayout::large();
        let (from, to) = ((7, 1), (1, 10));
        let sp = shortest_path(&l, from, to).unwrap();
        let d = bfs_distances(&l, from)[to.0 * l.cols() + to.1].unwrap();
        assert_eq!(sp.len(), d + 1);
        assert!(is_valid_route(&l, &sp, from, to));
        let routes = near_shortest_routes(&l, from, to, 4, 64);
        assert!(
            routes.len() >= 2,
            "the large maze has loops: {} routes",
            routes.len()
        );
        assert_eq!(routes[0].len(), sp.len());
        for r in &routes {
            assert!(is_valid_route(&l, r, from, to));
            assert!(r.len() <= sp.len() + 4);
        }
        let uniq: std::collections::BTreeSet<_> = routes.iter().collect();
        assert_eq!(uniq.len(), routes.len(), "routes are distinct");
        assert!(near_shortest_routes(&l, from, to, 4, 1).len() == 1);
    }

    #[test]
    fn open_room_enumeration_is_capped() {
        // A 5 x 5 open room has many equal-length routes between opposite corners (C(8,4)=70).
        let room = MazeLayout::parse(&format!(
            "{}\n{}{}",
            "#######",
            "#OOOOO#\n".repeat(5),
            "#######"
        ))
        .unwrap();
        let all = near_shortest_routes(&room, (1, 1), (5, 5), 0, 1000);
        assert_eq!(all.len(), 70);
        assert_eq!(near_shortest_routes(&room, (1, 1), (5, 5), 0, 10).len(), 10);
    }
}
