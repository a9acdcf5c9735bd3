"""How an action goal ends, by name: the terminal states a goal's owner hands to its action
server (kapvik_planner.action_server) and the trajectory follower decides. Pure."""

SUCCEEDED, ABORTED, CANCELED = 'succeeded', 'aborted', 'canceled'
